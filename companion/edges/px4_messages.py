"""PX4's messages as MAVSDK hands them over (mavlink_direct's JSON fields, telemetry's
structs) to the app's types: odometry, PX4's thrust, its estimator's flags and origin.

Frames (docs/design.md, "Conventions"): position local NED, quaternion body FRD -> NED,
velocity NED although MAVSDK calls the field ``velocity_body``, angular velocity body FRD.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from ..core.frames import rotation_from_quaternion


@dataclass(frozen=True)
class Odometry:
    """One PX4 odometry sample in core conventions; ``received_s`` is our monotonic clock."""

    received_s: float
    time_usec: int
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    R_body_to_ned: np.ndarray
    rates_frd_rad_s: np.ndarray
    # ODOMETRY's estimator reset counter (PX4 counts its EKF's position resets); None where
    # the link does not carry it.
    reset_counter: int | None = None
    # The EKF's own position variance, north east down [m^2] (ODOMETRY's pose_covariance
    # diagonal); None where unknown (MAVLink: NaN first) or not carried.
    position_variance_ned_m2: np.ndarray | None = None

    def finite(self) -> bool:
        # One sum: NaN or inf anywhere makes it non-finite (checked every tick).
        total = float(self.position_ned.sum() + self.velocity_ned.sum() + self.R_body_to_ned.sum())
        return math.isfinite(total)


@dataclass(frozen=True)
class AutopilotIdentity:
    """What PX4 reported of itself (``app/simulation.py`` reads it); None: no answer."""

    vendor_id: int | None
    product_id: int | None
    sys_hitl: int | None


def px4_thrust_from_json(fields_json: str, received_s: float) -> tuple[float, float] | None:
    """(received_s, thrust) of an ATTITUDE_TARGET's fields, None unless a finite 0..1."""
    try:
        thrust = float(json.loads(fields_json)["thrust"])
    except (ValueError, KeyError, TypeError):
        return None
    return (received_s, thrust) if 0.0 <= thrust <= 1.0 else None


def _number(value: object) -> float:
    """A MAVLink float as mavlink_direct's JSON has it: NaN and inf come as null."""
    return math.nan if value is None else float(value)


def odometry_from_mavlink_json(fields_json: str, received_s: float) -> Odometry | None:
    """ODOMETRY (331) as MAVSDK's mavlink_direct hands it over: its MAVLink fields in JSON
    (PX4: position and velocity NED, q body to NED, rates body FRD). None if it is not one."""
    try:
        f = json.loads(fields_json)
        q = [_number(v) for v in f["q"]]
        return Odometry(
            received_s=received_s,
            time_usec=int(f["time_usec"]),
            position_ned=np.array([_number(f[k]) for k in ("x", "y", "z")]),
            velocity_ned=np.array([_number(f[k]) for k in ("vx", "vy", "vz")]),
            R_body_to_ned=rotation_from_quaternion(*q),
            rates_frd_rad_s=np.array(
                [_number(f[k]) for k in ("rollspeed", "pitchspeed", "yawspeed")]
            ),
            reset_counter=int(f["reset_counter"]),
            position_variance_ned_m2=position_variance(f.get("pose_covariance")),
        )
    except (ValueError, KeyError, TypeError, IndexError, OverflowError):
        return None


def estimator_flags_from_json(fields_json: str) -> int | None:
    """ESTIMATOR_STATUS's ``flags`` (ESTIMATOR_STATUS_FLAGS), None if it is not one."""
    try:
        return int(json.loads(fields_json)["flags"])
    except (ValueError, KeyError, TypeError):
        return None


def origin_from_json(fields_json: str) -> tuple[float, float, float] | None:
    """GPS_GLOBAL_ORIGIN as (latitude deg, longitude deg, altitude m), None if not one."""
    try:
        f = json.loads(fields_json)
        return (int(f["latitude"]) * 1e-7, int(f["longitude"]) * 1e-7, int(f["altitude"]) * 1e-3)
    except (ValueError, KeyError, TypeError):
        return None


# Where x, y and z's variances sit in MAVLink's row-major upper triangle of a 6x6 covariance.
_POSE_VARIANCE_INDICES = (0, 6, 11)


def position_variance(pose_covariance: object) -> np.ndarray | None:
    """The position variances [m^2] of ODOMETRY's ``pose_covariance``, or None: unknown (NaN
    first, as MAVLink marks it), absent, or not three finite non-negative numbers."""
    if not isinstance(pose_covariance, list | tuple) or len(pose_covariance) < 21:
        return None
    try:
        variance = np.array([_number(pose_covariance[i]) for i in _POSE_VARIANCE_INDICES])
    except (TypeError, ValueError):
        return None
    if not (np.all(np.isfinite(variance)) and np.all(variance >= 0.0)):
        return None
    return variance


def odometry_from_mavsdk(
    sample: object, received_s: float, reset_counter: int | None = None
) -> Odometry:
    p, q, v, w = sample.position_body, sample.q, sample.velocity_body, sample.angular_velocity_body
    return Odometry(
        reset_counter=reset_counter,
        received_s=received_s,
        time_usec=int(sample.time_usec),
        position_ned=np.array([p.x_m, p.y_m, p.z_m], dtype=float),
        velocity_ned=np.array([v.x_m_s, v.y_m_s, v.z_m_s], dtype=float),
        R_body_to_ned=rotation_from_quaternion(q.w, q.x, q.y, q.z),
        rates_frd_rad_s=np.array([w.roll_rad_s, w.pitch_rad_s, w.yaw_rad_s], dtype=float),
    )
