"""The mock PX4's estimator when it is fed external odometry (``--estimator external``): what
EKF2 did with ODOMETRY from outside on PX4 SITL (docs/px4.md, "Flying without GPS").

Measured there: with the odometry fused (EKF2_EV_CTRL 15, GPS and magnetometer off) EKF2
stayed within the odometry's own error of the truth (1.3-2.6 cm std for 1.5 cm of noise),
heading with it; it resets its position to the odometry when the odometry's reset_counter
changes, and when the odometry returns after a gap (4-7 cm on a 0.5 s gap), counting it in
its own ODOMETRY's reset_counter; through a gap it dead-reckons on its IMU, and after
EKF2_NOAID_TOUT (5 s) without aiding its position is invalid.

So the estimate here is the truth plus the odometry's error at the time it measured (the
arrival minus EKF2_EV_DELAY, the truth looked up in a short history), low-passed as the
EKF's fusion smooths it; through a gap the error grows as an IMU's does.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from .scene import yaw_matrix

# PX4's EKF2 defaults (this build: `param show`), and the external-odometry profile
# (config/px4/external_odometry.params), as the mock reports them.
EKF2_DEFAULTS = {"EKF2_EV_CTRL": 0, "EKF2_GPS_CTRL": 7, "EKF2_MAG_TYPE": 0, "EKF2_HGT_REF": 1}
EKF2_EXTERNAL = {"EKF2_EV_CTRL": 15, "EKF2_GPS_CTRL": 0, "EKF2_MAG_TYPE": 5, "EKF2_HGT_REF": 3}

GAP_RESET_S = 0.4  # odometry back after a longer gap: EKF2 resets to it
NO_AID_TIMEOUT_S = 5.0  # EKF2_NOAID_TOUT: no aiding this long, no valid position
SMOOTHING = 0.3  # the share of each sample's error the estimate takes
DEAD_RECKONING_M_S2 = 0.05  # the IMU's error, as an acceleration bias while unaided


def _yaw(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])


class VisionEstimator:
    def __init__(self, ev_delay_s: float) -> None:
        self.ev_delay_s = ev_delay_s
        self._truth: deque[tuple[float, np.ndarray, float]] = deque(maxlen=2000)
        self.error_ned = np.zeros(3)
        self.yaw_error_rad = 0.0
        self.last_vision_s: float | None = None
        self._vision_resets: int | None = None
        self.resets = 0  # what the mock's ODOMETRY counts on top of its own
        self.samples = 0

    def record_truth(self, t: float, position_ned: np.ndarray, R: np.ndarray) -> None:
        self._truth.append((t, position_ned.copy(), _yaw(R)))

    def _truth_at(self, t: float) -> tuple[np.ndarray, float] | None:
        if not self._truth:
            return None
        i = min(
            bisect.bisect_left(self._truth, t, key=lambda entry: entry[0]), len(self._truth) - 1
        )
        return self._truth[i][1], self._truth[i][2]

    def on_vision(self, now: float, position_ned: np.ndarray, R: np.ndarray, resets: int) -> None:
        """One ODOMETRY from the companion (frame LOCAL_FRD: taken as the local frame)."""
        if not (np.all(np.isfinite(position_ned)) and np.all(np.isfinite(R))):
            return
        truth = self._truth_at(now - self.ev_delay_s)
        if truth is None:
            return
        error = position_ned - truth[0]
        yaw_error = math.remainder(_yaw(R) - truth[1], math.tau)
        gap = None if self.last_vision_s is None else now - self.last_vision_s
        jumped = self._vision_resets is not None and resets != self._vision_resets
        if self.last_vision_s is None or jumped or (gap is not None and gap > GAP_RESET_S):
            if self.last_vision_s is not None:
                self.resets += 1  # EKF2 resets to the odometry, and says so
            self.error_ned, self.yaw_error_rad = error, yaw_error
        else:
            self.error_ned = self.error_ned + SMOOTHING * (error - self.error_ned)
            self.yaw_error_rad += SMOOTHING * math.remainder(
                yaw_error - self.yaw_error_rad, math.tau
            )
        self._vision_resets = resets
        self.last_vision_s = now
        self.samples += 1

    def aided(self, now: float) -> bool:
        """Whether EKF2 has a position: odometry fused within NO_AID_TIMEOUT_S."""
        return self.last_vision_s is not None and now - self.last_vision_s <= NO_AID_TIMEOUT_S

    def estimate(
        self, now: float, position_ned: np.ndarray, velocity_ned: np.ndarray, R: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The estimate of the true state given: (position, velocity, attitude)."""
        error = self.error_ned
        velocity_error = np.zeros(3)
        if self.last_vision_s is not None:
            gap = now - self.last_vision_s
            if gap > 0.05:  # unaided: the IMU's error grows (one fixed direction, level)
                growth = 0.5 * DEAD_RECKONING_M_S2 * gap * gap
                error = error + np.array([growth, growth, 0.0]) / math.sqrt(2.0)
                velocity_error = np.array([1.0, 1.0, 0.0]) * DEAD_RECKONING_M_S2 * gap
        return (
            position_ned + error,
            velocity_ned + velocity_error,
            yaw_matrix(self.yaw_error_rad) @ R,
        )
