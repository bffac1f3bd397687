"""The horizontal acceleration that model (9) does not explain: drag, wind, a tilted thrust.

Model (9) has no drag, ``v' = g e3 - (T/m) R e3``, but a real vehicle (and PX4's SIH, whose
``SIH_KDV`` is 1 N s/m on 1 kg) loses about 1 m/s^2 to drag at 1 m/s. The reference
controller's ``K_v e_v`` alone then pays for it with a velocity error of ``m d / K_v``: a
1 m/s command tracked at 0.65 m/s. The estimate here is

    d = LPF_tau( (v_k - v_{k-1}) / (t_k - t_{k-1})  -  a_model ),   a_model = g e3 - (T/m) R e3

over consecutive odometry samples, low-passed with time constant ``tau`` and bounded by
``max_m_s2``, horizontal components only: the vertical one is what the hover-throttle
adaptation (``core.thrust``) already learns, and two integrators on one error would fight.
The reference controller takes ``a_d - d`` as its feedforward, so that the commanded thrust
vector also cancels the disturbance.
"""

from __future__ import annotations

import math

import numpy as np

from .model import acceleration_ned


class HorizontalDisturbance:
    def __init__(self, time_constant_s: float = 0.4, max_m_s2: float = 3.0) -> None:
        if not time_constant_s > 0.0 or not max_m_s2 > 0.0:
            raise ValueError("disturbance time constant and bound must be > 0")
        self.tau_s = time_constant_s
        self.max_m_s2 = max_m_s2
        self.estimate_ned = np.zeros(3)
        self._last: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        self.estimate_ned = np.zeros(3)
        self._last = None

    def update(
        self,
        t_s: float,
        velocity_ned: np.ndarray,
        R_body_to_ned: np.ndarray,
        thrust_n: float,
        mass: float,
        g: float,
    ) -> np.ndarray:
        """One odometry sample (its time, velocity, attitude; the modelled thrust)."""
        last, self._last = self._last, (t_s, velocity_ned.copy())
        if last is None:
            return self.estimate_ned
        dt = t_s - last[0]
        if not 1e-4 < dt < 0.2:  # a gap: the difference says nothing about this instant
            return self.estimate_ned
        measured = (velocity_ned - last[1]) / dt
        residual = measured - acceleration_ned(R_body_to_ned, thrust_n, mass, g)
        residual[2] = 0.0
        if not np.isfinite(residual).all():
            return self.estimate_ned
        a = 1.0 - math.exp(-dt / self.tau_s)
        d = self.estimate_ned + a * (residual - self.estimate_ned)
        norm = float(np.linalg.norm(d))
        self.estimate_ned = d if norm <= self.max_m_s2 else d * (self.max_m_s2 / norm)
        return self.estimate_ned
