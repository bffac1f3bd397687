"""A velocity consistent with the autopilot's own position: odometry's velocity plus the
low-passed difference between its position's rate and that velocity.

    b_k = b_{k-1} + (1 - exp(-dt/tau)) (((p_k - p_{k-1}) / dt - v_k) - b_{k-1}),   |b| <= b_max
    v_hat_k = v_k + b_k

A complementary filter: the velocity's own high frequencies, the position's low ones. Why:
PX4's EKF on SIH reports a velocity that its own position does not follow (flying 1 m/s
north, the EKF's position went 0.6 m/s east while its velocity said 0.0; 0.48 m/s rms from
the truth). A controller holding a position and a velocity that disagree settles with
``K_v b = -K_x e``: a steady climb or drift; a barrier reading ``d . v`` misjudges the
approach by ``b``. With tau 0.5 s the error to the truth fell to 0.21 m/s rms on the same
flight (docs/px4.md, "Flying PX4"). On external odometry EKF2's position is within a
centimetre of the truth, but its velocity still wanders a few cm/s on SIH's noisy IMU, as
its position's rate says: with tau 0.3 s the hover's std on the truth was 0.015 / 0.019 m
(N/E) and its drift 0.019 m, without the correction 0.022 / 0.025 m and 0.033 m; the 1 m/s
step 0.053 against 0.043 m/s rms (``scripts/px4_hold_probe.py``; docs/px4.md, "Holding
position"). Where the estimator is consistent (the mock), ``b`` stays near zero and this
changes nothing; ``time_constant_s=None`` turns it off.

A sample whose position jumped (an estimator reset: ``reset_counter`` changed, or the rate
disagrees with the velocity by more than ``max_residual_m_s``) is not used, and a gap longer
than ``max_dt_s`` restarts the difference, so a reset never enters the velocity.
"""

from __future__ import annotations

import math

import numpy as np


class ConsistentVelocity:
    def __init__(
        self,
        time_constant_s: float | None = 0.3,
        max_bias_m_s: float = 1.0,
        max_residual_m_s: float = 3.0,
        max_dt_s: float = 0.2,
    ) -> None:
        if time_constant_s is not None and time_constant_s <= 0.0:
            raise ValueError("velocity filter time constant must be > 0 (None: off)")
        if min(max_bias_m_s, max_residual_m_s, max_dt_s) <= 0.0:
            raise ValueError("velocity filter constants must be > 0")
        self.tau_s = time_constant_s  # None: off, PX4's velocity as it is
        self.max_bias = max_bias_m_s
        self.max_residual = max_residual_m_s
        self.max_dt = max_dt_s
        self.bias_ned = np.zeros(3)
        self._last: tuple[float, list[float], int] | None = None
        self.rejected = 0

    def update(
        self, t_s: float, position_ned: np.ndarray, velocity_ned: np.ndarray, reset_counter: int
    ) -> np.ndarray:
        """One odometry sample; the velocity to fly on.

        Plain floats: this runs before every setpoint, where numpy's per-call overhead on
        3-vectors would cost more than the arithmetic."""
        if self.tau_s is None:
            return velocity_ned.copy()
        p = position_ned.tolist()
        v = velocity_ned.tolist()
        last, self._last = self._last, (t_s, p, reset_counter)
        b = self.bias_ned.tolist()
        if last is not None and last[2] == reset_counter and 1e-4 < t_s - last[0] <= self.max_dt:
            dt = t_s - last[0]
            residual = [(p[i] - last[1][i]) / dt - v[i] for i in range(3)]
            worst = max(abs(r) for r in residual)
            if not math.isfinite(worst) or worst > self.max_residual:
                self.rejected += 1
            else:
                a = 1.0 - math.exp(-dt / self.tau_s)
                lim = self.max_bias
                b = [min(max(b[i] + a * (residual[i] - b[i]), -lim), lim) for i in range(3)]
                self.bias_ned = np.array(b)
        return np.array([v[0] + b[0], v[1] + b[1], v[2] + b[2]])
