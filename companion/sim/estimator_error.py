"""An autopilot estimate that drifts the way PX4's EKF drifted on SIH, for the mock and the
fast mode (the simulated LiDAR keeps scanning at the true pose, so the map the app builds is
registered with the drifting estimate, as it is against PX4).

Measured against SIH's truth in PX4's own Hold (``scripts/px4_ekf_probe.py``, docs/px4.md, "Flying
PX4"): the EKF's horizontal velocity was off by 0.12-0.37 m/s rms, correlated over about 3 s
(autocorrelation 0.45-0.74 at 3 s), and up to 0.9 m/s at times; its position by 0.14-0.41 m
rms, decorrelating within 5-10 s. The two are *not* one consistent error: the position
error's rate was only 0.03-0.09 m/s rms (1 s smoothing), correlated 0.13-0.39 with the
velocity error. So a static surface, mapped with the estimate's pose, moves in the estimate's
frame at about 0.05-0.1 m/s, while the velocity flown on is off by 0.25. Heading came out
0.2 deg or 13-20 deg off in identical runs, roll and pitch 1.6-2.6 deg. Modelled here with
first-order Gauss-Markov processes (each ``x' = -x / tau + sigma sqrt(2 / tau) w``):

- a velocity error ``b_v`` reported on top of the true velocity (sigma horizontally and
  vertically apart, tau), independent of the position error;
- a position error driven by a slow rate ``w`` (Gauss-Markov) and pulled back by GPS:
  ``e_p' = w - e_p / tau_gps``;
- heading and tilt errors: the estimated attitude is the true one turned by them.

Nothing here is in the product: the mock and the fast mode apply it to what they report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EstimatorDriftConfig:
    velocity_sigma_m_s: float = 0.28
    velocity_tau_s: float = 3.0
    vertical_velocity_sigma_m_s: float = 0.1
    position_rate_sigma_m_s: float = 0.08
    position_rate_tau_s: float = 3.0
    gps_pull_tau_s: float = 5.0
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
        self.position_error_rate_ned = np.zeros(3)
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
        w = self.position_error_rate_ned
        w[:] = self._markov(w, c.position_rate_sigma_m_s, c.position_rate_tau_s, dt_s)
        e = self.position_error_ned
        e += (w - e / c.gps_pull_tau_s) * dt_s
        self.heading_error_rad = self._markov(
            self.heading_error_rad, math.radians(c.heading_sigma_deg), c.heading_tau_s, dt_s
        )
        self.tilt_error_rad = self._markov(
            self.tilt_error_rad, math.radians(c.tilt_sigma_deg), c.tilt_tau_s, dt_s
        )

    def position_variance_m2(self) -> float:
        """The position error's stationary variance, per axis, as an EKF would report it:
        a Gauss-Markov rate (sigma_w, tau_w) through the GPS pull (tau_g) has
        ``sigma_w^2 tau_g^2 tau_w / (tau_w + tau_g)`` (0.25 m sd with the defaults; PX4's EKF
        on SIH says 0.20)."""
        c = self.config
        tau_w, tau_g = c.position_rate_tau_s, c.gps_pull_tau_s
        return c.position_rate_sigma_m_s**2 * tau_g**2 * tau_w / (tau_w + tau_g)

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
