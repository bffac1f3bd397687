"""ROS's odometry frames to PX4's, through the configured extrinsic (pure; no I/O).

ROS (REP 103/105): the pose of the body (FLU: x forward, y left, z up) in the odometry's
world (ENU: x east, y north, z up, or the odometry's start heading in its place); the twist
in the body. PX4: the pose of its body (FRD) in a local NED frame, the velocity in the body
(MAVLink ODOMETRY with ``child_frame_id`` BODY_FRD), covariances on the same axes.

    R_ned_enu = [[0,1,0],[1,0,0],[0,0,-1]]       (a reflection: swaps x/y, flips z)
    R_flu_frd = diag(1,-1,-1)
    R_px4_to_ned = R_ned_enu R_flu_to_enu R_flu_frd R_px4_to_odom
    p_px4_ned    = R_ned_enu p_enu - R_px4_to_ned t

with ``R_px4_to_odom = R_odom_to_px4^T``, where ``R_odom_to_px4`` (config
``external_odometry.body_rotation``) takes the odometry's body axes (after FLU -> FRD) to
PX4's, and ``t`` (``body_translation_m``) is the odometry's body origin in PX4's body (FRD):
the sensor's lever arm. The body velocity of PX4's origin is the odometry's plus the lever
arm's rotation, v_px4 = R_odom_to_px4 (v_odom_frd) - omega_px4 x t.

A world frame that is not north-aligned (any odometry's, without GPS) is sent as MAVLink's
LOCAL_FRD: PX4 then takes its heading from the odometry (EKF2_MAG_TYPE none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.frames import quat_from_rot, rotation_from_quaternion, rotation_problem
from .message import RosOdometry

R_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_FLU_FRD = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Extrinsic:
    """The odometry's body (FRD) to PX4's body: rotation and lever arm (module docstring)."""

    R_odom_to_px4: np.ndarray
    translation_px4_frd_m: np.ndarray

    def __post_init__(self) -> None:
        problem = rotation_problem(self.R_odom_to_px4)
        if problem is not None:
            raise ValueError(f"body_rotation is {problem}")


@dataclass(frozen=True)
class VisionOdometry:
    """What goes to PX4 as ODOMETRY (frame LOCAL_FRD, child BODY_FRD, estimator VISION)."""

    stamp_s: float  # the source's stamp
    position_ned_m: np.ndarray
    q_px4_to_ned_wxyz: np.ndarray
    velocity_frd_m_s: np.ndarray  # NaN: the source sends none (PX4 then fuses no velocity)
    rates_frd_rad_s: np.ndarray
    pose_covariance_ned: np.ndarray  # (6, 6): x y z (NED), rotation about N E D
    velocity_covariance_frd: np.ndarray  # (6, 6): vx vy vz, rates (FRD)
    reset_counter: int


def _block(R: np.ndarray, C: np.ndarray) -> np.ndarray:
    B = np.zeros((6, 6))
    B[:3, :3] = B[3:, 3:] = R
    return B @ C @ B.T


def to_px4(
    sample: RosOdometry,
    extrinsic: Extrinsic,
    pose_covariance: np.ndarray,
    twist_covariance: np.ndarray,
    reset_counter: int,
    use_twist: bool = True,
) -> VisionOdometry:
    """The ROS sample as PX4's vision odometry (module docstring). ``pose_covariance`` and
    ``twist_covariance`` are the ones to carry (the source's, or the configured ones in
    ROS axes); the quaternion must be finite and unit (the gate checks it first)."""
    x, y, z, w = sample.quaternion_xyzw
    R_flu_to_enu = rotation_from_quaternion(w, x, y, z)
    R_odom_frd_to_ned = R_NED_ENU @ R_flu_to_enu @ R_FLU_FRD
    R_px4_to_ned = R_odom_frd_to_ned @ extrinsic.R_odom_to_px4.T
    t = extrinsic.translation_px4_frd_m
    position_ned = R_NED_ENU @ sample.position_enu_m - R_px4_to_ned @ t
    # The body axes: the odometry's FLU -> its FRD -> PX4's FRD.
    R_flu_to_px4 = extrinsic.R_odom_to_px4 @ R_FLU_FRD
    rates = R_flu_to_px4 @ sample.rates_flu_rad_s
    if use_twist:
        velocity = R_flu_to_px4 @ sample.velocity_flu_m_s - np.cross(rates, t)
        velocity_covariance = _block(R_flu_to_px4, twist_covariance)
    else:
        velocity = np.full(3, np.nan)
        velocity_covariance = np.full((6, 6), np.nan)
    return VisionOdometry(
        stamp_s=sample.stamp_s,
        position_ned_m=position_ned,
        q_px4_to_ned_wxyz=quat_from_rot(R_px4_to_ned),
        velocity_frd_m_s=velocity,
        rates_frd_rad_s=rates,
        pose_covariance_ned=_block(R_NED_ENU, pose_covariance),
        velocity_covariance_frd=velocity_covariance,
        reset_counter=reset_counter,
    )


def from_px4_pose(
    position_ned_m: np.ndarray, R_px4_to_ned: np.ndarray, extrinsic: Extrinsic
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse for the pose, (position ENU, quaternion xyzw): what an odometry mounted
    by ``extrinsic`` reports when PX4's body is there (the simulated odometry uses it)."""
    R_odom_frd_to_ned = R_px4_to_ned @ extrinsic.R_odom_to_px4
    R_flu_to_enu = R_NED_ENU @ R_odom_frd_to_ned @ R_FLU_FRD
    position_enu = R_NED_ENU @ (position_ned_m + R_px4_to_ned @ extrinsic.translation_px4_frd_m)
    w, x, y, z = quat_from_rot(R_flu_to_enu)
    return position_enu, np.array([x, y, z, w])
