"""Rotation helpers for the NED world frame and the FRD body frame.

``R`` always maps body FRD vectors to world NED: ``v_ned = R @ v_frd``.
"""

from __future__ import annotations

import math

import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


def hat(w: np.ndarray) -> np.ndarray:
    """The skew-symmetric matrix ``[w]x`` with ``hat(w) @ b == cross(w, b)``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]], dtype=np.float64)


def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation ``exp([w]x)`` for a rotation vector ``w`` [rad]."""
    angle = math.sqrt(float(w @ w))
    K = hat(w)
    if angle < 1e-8:
        # Second-order Taylor expansion; exact to float64 for such small angles.
        return np.eye(3) + K + 0.5 * (K @ K)
    return (
        np.eye(3)
        + (math.sin(angle) / angle) * K
        + ((1.0 - math.cos(angle)) / (angle * angle)) * (K @ K)
    )


def rotation_from_euler_frd(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Body FRD -> NED rotation from aerospace Z-Y-X Euler angles (yaw, then pitch, then roll)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def yaw_of(R: np.ndarray) -> float:
    """Heading [rad] of the body x axis projected on the NED horizontal plane."""
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


def rotation_from_quaternion(w: float, x: float, y: float, z: float) -> np.ndarray:
    """Body-to-NED rotation of a Hamilton quaternion [w, x, y, z], normalised here (PX4's may
    drift by 1e-7); a zero or non-finite quaternion gives an all-NaN matrix."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0 or not math.isfinite(n):
        return np.full((3, 3), np.nan)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_rot(R: np.ndarray) -> np.ndarray:
    """[w, x, y, z] of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def rotation_problem(R: np.ndarray, tolerance: float = 1e-6) -> str | None:
    """Why ``R`` is no rotation (not 3x3, not orthonormal, a reflection), or None."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return "not a finite 3x3 matrix"
    if np.max(np.abs(R @ R.T - np.eye(3))) > tolerance:
        return "not orthonormal (R R^T != I)"
    if np.linalg.det(R) < 0.0:
        return "a reflection (det -1), not a rotation"
    return None
