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


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` (the paper's ``(.)^``), taking the skew part of ``S``."""
    return np.array(
        [0.5 * (S[2, 1] - S[1, 2]), 0.5 * (S[0, 2] - S[2, 0]), 0.5 * (S[1, 0] - S[0, 1])]
    )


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


def orthonormality_error(R: np.ndarray) -> float:
    """max |R^T R - I|, the distance of ``R`` from SO(3) ignoring the sign of det."""
    return float(np.max(np.abs(R.T @ R - np.eye(3))))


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
