"""The Zenoh key expressions a ROS 2 PointCloud2 topic arrives on (no heavy imports: the app's
main process reads them; the perception process subscribes).

zenoh-bridge-ros2dds puts a DDS topic on the topic's name without its leading slash
(``ouster/points``). rmw_zenoh, ROS 2's own Zenoh middleware, puts it on
``<ROS_DOMAIN_ID>/<topic>/<DDS type name>/<type hash>`` (rmw_zenoh's design, "Topic and
Service name mapping"). The type hash differs between ROS 2 releases (RIHS01_... since Iron,
``TypeHashNotSupported`` on Humble), so that one chunk is a wildcard; the domain, the topic
and the type are not, so nothing but a PointCloud2 on that topic in that domain is taken.
"""

from __future__ import annotations

POINTCLOUD2_DDS_TYPE = "sensor_msgs::msg::dds_::PointCloud2_"


def rmw_zenoh_key(domain_id: int, topic: str) -> str:
    """The key expression rmw_zenoh publishes a PointCloud2 topic on, any type hash (the
    rule of edges/zenoh_session.rmw_zenoh_key, kept here free of the zenoh import)."""
    return f"{int(domain_id)}/{topic.strip('/')}/{POINTCLOUD2_DDS_TYPE}/*"


def cloud_keys(key: str | None, ros2_topic: str | None, ros2_domain: int) -> list[str]:
    """The key expressions perception subscribes to (the bridge's, rmw_zenoh's)."""
    keys = [] if key is None else [key]
    if ros2_topic is not None:
        keys.append(rmw_zenoh_key(ros2_domain, ros2_topic))
    return keys
