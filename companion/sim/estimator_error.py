"""An autopilot estimate that drifts the way PX4's EKF drifted on SIH, for the mock and the
fast mode (the simulated LiDAR keeps scanning at the true pose, so the map the app builds is
registered with the drifting estimate, as it is against PX4).

Measured against SIH's truth in flight (README, "Flying PX4"): the EKF's velocity was off by
0.2-0.9 m/s for seconds at a time (0.23-0.34 m/s rms), its position by 0.1-0.6 m (pulled back
by GPS over seconds), its heading by 3-15 deg and its roll and pitch by 1.6-2.6 deg. Modelled
here as first-order Gauss-Markov processes (each ``x' = -x / tau + sigma sqrt(2 / tau) w``):

- a velocity error ``b_v`` (sigma horizontally and vertically apart, tau), and the position
  error it integrates, ``e_p' = b_v - e_p / tau_gps``: the estimate's own position and
  velocity stay consistent except for the GPS's pull, as the EKF's did (vertically 0.1 m/s
  rms on SIH);
- heading and tilt errors: the estimated attitude is the true one turned by them.

Nothing here is in the product: the mock and the fast mode apply it to what they report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EstimatorDriftConfig:
    velocity_sigma_m_s: float = 0.3
    velocity_tau_s: float = 3.0
    gps_pull_tau_s: float = 4.0
    vertical_velocity_sigma_m_s: float = 0.1
    heading_sigma_deg: float = 6.0
    heading_tau_s: float = 15.0
    tilt_sigma_deg: float = 1.5
    tilt_tau_s: float = 8.0


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _small_tilt(roll: float, pitch: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return ry @ rx


class EstimatorDrift:
    def __init__(self, config: EstimatorDriftConfig, seed: int = 0) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed + 7919)
        self.velocity_error_ned = np.zeros(3)
        self.position_error_ned = np.zeros(3)
        self.heading_error_rad = 0.0
        self.tilt_error_rad = np.zeros(2)

    def _markov(self, x, sigma: float, tau: float, dt: float):
        shape = np.shape(x)
        noise = self._rng.standard_normal(shape) if shape else float(self._rng.standard_normal())
        return x - x * (dt / tau) + sigma * math.sqrt(2.0 * dt / tau) * noise

    def step(self, dt_s: float) -> None:
        c = self.config
        b = self.velocity_error_ned
        b[:2] = self._markov(b[:2], c.velocity_sigma_m_s, c.velocity_tau_s, dt_s)
        b[2] = self._markov(b[2], c.vertical_velocity_sigma_m_s, c.velocity_tau_s, dt_s)
        e = self.position_error_ned
        e += (b - e / c.gps_pull_tau_s) * dt_s
        self.heading_error_rad = self._markov(
            self.heading_error_rad, math.radians(c.heading_sigma_deg), c.heading_tau_s, dt_s
        )
        self.tilt_error_rad = self._markov(
            self.tilt_error_rad, math.radians(c.tilt_sigma_deg), c.tilt_tau_s, dt_s
        )

    def apply(
        self, position_ned: np.ndarray, velocity_ned: np.ndarray, R_body_to_ned: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the estimator reports for this true state."""
        R_err = _rot_z(self.heading_error_rad) @ _small_tilt(*self.tilt_error_rad)
        return (
            position_ned + self.position_error_ned,
            velocity_ned + self.velocity_error_ned,
            R_err @ R_body_to_ned,
        )
