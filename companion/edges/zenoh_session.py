"""The Zenoh session of every link (LiDAR, teleop, the simulated sensor): how it is
configured, and the one-slot hand-over of the newest sample a subscriber receives.

Peer mode on loopback needs explicit endpoints when multicast scouting is off (it is off
everywhere here: a vehicle does not announce itself on the network it joins).
"""

from __future__ import annotations

import json
import threading

import zenoh


def zenoh_config(
    mode: str, listen: list[str], connect: list[str], config_file: str = ""
) -> zenoh.Config:
    """Peer (or client) mode with explicit endpoints and multicast scouting off.

    ``config_file``: a Zenoh JSON5 configuration to start from, for what Zenoh itself
    enforces: TLS with mutual authentication (``transport.link.tls``) and access control
    (``access_control``). See config/zenoh/. The mode and the endpoints given here win."""
    config = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


def rmw_zenoh_key(domain_id: int, topic: str, dds_type: str) -> str:
    """The key expression rmw_zenoh publishes a ROS 2 topic of ``dds_type`` on, any type
    hash: ``<ROS_DOMAIN_ID>/<topic>/<DDS type name>/<type hash>`` (rmw_zenoh's design, "Topic
    and Service name mapping"). The hash differs between ROS 2 releases (RIHS01_... since
    Iron, ``TypeHashNotSupported`` on Humble), so that chunk alone is a wildcard."""
    return f"{int(domain_id)}/{topic.strip('/')}/{dds_type}/*"


class NewestSample:
    """One slot: the newest payload from any of the subscribers; ``take`` waits for one."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._payload = None
        self._closed = False
        self.replaced = 0  # payloads dropped unread for a newer one

    def put(self, sample: zenoh.Sample) -> None:
        with self._cond:
            if self._payload is not None:
                self.replaced += 1
            self._payload = sample.payload
            self._cond.notify()

    def take(self, timeout_s: float = 0.5):
        with self._cond:
            if self._payload is None and not self._closed:
                self._cond.wait(timeout_s)
            payload, self._payload = self._payload, None
            return payload

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
