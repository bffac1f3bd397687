"""The external odometry as MAVLink ODOMETRY's fields, for MAVSDK's mavlink_direct (pure).

frame_id LOCAL_NED, child_frame_id BODY_FRD, estimator type VISION, ``time_usec`` 0 (PX4
stamps it on arrival); why not MAVSDK's mocap plugin: edges/px4.send_vision_odometry.
NaN, MAVLink's "unknown", goes as JSON null, as mavlink_direct hands it over itself.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .frames import VisionOdometry

# MAVLink's enums (common.xml), named here rather than importing pymavlink on the way to PX4.
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_ESTIMATOR_TYPE_VISION = 2


def upper_triangle(C: np.ndarray) -> list[float | None]:
    """MAVLink's row-major upper triangle (21 numbers) of a 6x6 covariance; NaN as null
    (mavlink_direct's JSON: MAVLink's "unknown" NaN)."""
    return [_json_float(C[i, j]) for i in range(6) for j in range(i, 6)]


def _json_float(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def odometry_json(vision: VisionOdometry) -> str:
    """ODOMETRY's fields for mavlink_direct (send_vision_odometry)."""
    p, v, w = vision.position_ned_m, vision.velocity_frd_m_s, vision.rates_frd_rad_s
    fields = {
        "time_usec": 0, "frame_id": MAV_FRAME_LOCAL_NED,
        "child_frame_id": MAV_FRAME_BODY_FRD,
        "x": float(p[0]), "y": float(p[1]), "z": float(p[2]),
        "q": [float(c) for c in vision.q_px4_to_ned_wxyz],
        "vx": _json_float(v[0]), "vy": _json_float(v[1]), "vz": _json_float(v[2]),
        "rollspeed": _json_float(w[0]), "pitchspeed": _json_float(w[1]),
        "yawspeed": _json_float(w[2]),
        "pose_covariance": upper_triangle(vision.pose_covariance_ned),
        "velocity_covariance": upper_triangle(vision.velocity_covariance_frd),
        "reset_counter": int(vision.reset_counter) % 256,
        "estimator_type": MAV_ESTIMATOR_TYPE_VISION, "quality": 100,
    }  # fmt: skip
    return json.dumps(fields)
