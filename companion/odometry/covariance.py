"""The covariance an odometry sample carries to PX4: the source's own, or the configured one
when it sends none (pure).

ROS leaves a covariance it does not know all zeros (nav_msgs/Odometry has no "unknown"
flag); one with a non-finite or negative variance is no covariance either. EKF2 weighs each
sample by these variances (``EKF2_EV_NOISE_MD 0``: the message's, floored by
``EKF2_EVP_NOISE``/``EVV``/``EVA``), so a zero would make it trust the source absolutely.
"""

from __future__ import annotations

import numpy as np


def usable(C: np.ndarray) -> bool:
    d = np.diag(C)
    return bool(np.all(np.isfinite(C)) and np.all(d >= 0.0) and np.any(d > 0.0))


def diagonal(position_std: float, rotation_std: float) -> np.ndarray:
    """A 6x6 covariance with these standard deviations (first three axes, last three)."""
    return np.diag([position_std**2] * 3 + [rotation_std**2] * 3)


def carried(C: np.ndarray, configured: np.ndarray) -> tuple[np.ndarray, bool]:
    """(the covariance to send, whether it is the configured one)."""
    return (C, False) if usable(C) else (configured, True)
