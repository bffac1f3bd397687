"""``nav_msgs/msg/Odometry`` in CDR (zenoh-bridge-ros2dds or rmw_zenoh) to a plain sample in
the source's own ROS frames, and back (for the simulated odometry).

CDR is decoded by ``rosbags``, as the point clouds are. Nothing is converted here: the pose
is in ``header.frame_id`` (REP 105's ``odom``, ENU), the twist in ``child_frame_id`` (the
body, FLU), the covariances row-major 6x6 over (x, y, z, rotation about x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rosbags.typesys import Stores, get_typestore

ODOMETRY = "nav_msgs/msg/Odometry"
ODOMETRY_DDS_TYPE = "nav_msgs::msg::dds_::Odometry_"
_TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)


class OdometryDecodeError(ValueError):
    """The payload is not a nav_msgs/Odometry in CDR; the message says why."""


@dataclass(frozen=True)
class RosOdometry:
    """One odometry sample as the source sent it (ROS frames, SI units)."""

    stamp_s: float  # header.stamp: the source's clock (ROS time, usually the system's)
    frame_id: str  # the pose's frame (the odometry's world, ENU)
    child_frame_id: str  # the twist's frame (the odometry's body, FLU)
    position_enu_m: np.ndarray  # (3,)
    quaternion_xyzw: np.ndarray  # (4,) body FLU -> world ENU, as ROS orders it
    velocity_flu_m_s: np.ndarray  # (3,) twist.linear, in the body
    rates_flu_rad_s: np.ndarray  # (3,) twist.angular, in the body
    pose_covariance: np.ndarray  # (6, 6), world axes
    twist_covariance: np.ndarray  # (6, 6), body axes


def decode_odometry(payload: bytes | memoryview) -> RosOdometry:
    try:
        msg = _TYPESTORE.deserialize_cdr(bytes(payload), ODOMETRY)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, IndexError, ...
        raise OdometryDecodeError(
            f"not a nav_msgs/Odometry in CDR: {type(exc).__name__}: {exc}"
        ) from None
    pose, twist = msg.pose.pose, msg.twist.twist
    return RosOdometry(
        stamp_s=msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
        frame_id=str(msg.header.frame_id),
        child_frame_id=str(msg.child_frame_id),
        position_enu_m=np.array([pose.position.x, pose.position.y, pose.position.z]),
        quaternion_xyzw=np.array(
            [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
        ),
        velocity_flu_m_s=np.array([twist.linear.x, twist.linear.y, twist.linear.z]),
        rates_flu_rad_s=np.array([twist.angular.x, twist.angular.y, twist.angular.z]),
        pose_covariance=np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6),
        twist_covariance=np.asarray(msg.twist.covariance, dtype=float).reshape(6, 6),
    )


def encode_odometry(sample: RosOdometry) -> bytes:
    """The inverse, as a ROS 2 odometry node publishes it."""
    t = _TYPESTORE.types
    sec = int(np.floor(sample.stamp_s))
    nanosec = min(round((sample.stamp_s - sec) * 1e9), 999_999_999)
    p, q = sample.position_enu_m, sample.quaternion_xyzw
    v, w = sample.velocity_flu_m_s, sample.rates_flu_rad_s
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[ODOMETRY](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
            frame_id=sample.frame_id,
        ),
        child_frame_id=sample.child_frame_id,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
            covariance=np.asarray(sample.pose_covariance, dtype=np.float64).reshape(36),
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=vec(x=v[0], y=v[1], z=v[2]), angular=vec(x=w[0], y=w[1], z=w[2])
            ),
            covariance=np.asarray(sample.twist_covariance, dtype=np.float64).reshape(36),
        ),
    )
    return bytes(_TYPESTORE.serialize_cdr(msg, ODOMETRY))
