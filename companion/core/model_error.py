"""A bound on model (9b)'s acceleration error, measured in flight (the robust chain's delta_a).

The barrier's model of the acceleration is ``a_model = g e3 - (T_est/m) R e3 + d_hat``: the
thrust the app believes it commanded (``core/thrust.py``: the hover throttle learnt, the
thrust's first-order lag) and the horizontal disturbance estimated (``core/disturbance.py``).
What the vehicle really does is ``a = a_model + e_a``. The error ``e_a`` is what neither
estimate has caught yet: a hover throttle learnt 6% high on a climb (PX4 SITL's forest: the
vehicle sat under the canopy with the throttle below the believed hover, the model taking it
as accelerating down at 0.6 m/s^2, and came to 0.44 m, eps 0.5), a gust the 0.4 s low-pass
has not followed, the drag of a manoeuvre, what the actuation-lag prediction misses.

Over a window of ``W`` seconds of odometry, the mean of the error is measured exactly up to
the velocity's noise:

    e_bar = (v(t) - v(t - W)) / W  -  (1/W) integral_{t-W}^{t} a_model dt

(the integral by the trapezoid rule over the samples), with a noise of about
``sqrt(2) sigma_v / W`` (0.03 m/s^2 for 1 cm/s of velocity noise and W = 0.5 s: the window is
why, not a per-sample difference, whose noise at 100 Hz is a hundred times larger). The bound
handed to the barrier is its magnitude's peak, decaying with ``hold_s``:

    delta_a(t) = min( max( |e_bar(t)|, delta_a(t - dt) exp(-dt / hold_s) ), max_m_s2 ).

Why a peak: an error that came once (a gust) may come again, and the barrier's condition is
an instantaneous one; why decaying: a hover throttle learnt right should stop costing
clearance. The chain (``core/cbf.py``, "Obstacles that appear to move") takes every obstacle
as accelerating towards the vehicle at delta_a, which for nu2 is exactly the worst case over
``|e_a| <= delta_a`` (docs/design.md, "One robust barrier").
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

MAX_SAMPLE_GAP_S = 0.2  # a longer gap between samples: the window restarts


class AccelerationErrorBound:
    """delta_a from the odometry's velocity against model (9b)'s acceleration (module doc)."""

    def __init__(self, window_s: float = 0.5, hold_s: float = 1.0, max_m_s2: float = 3.0):
        if not (window_s > 0.0 and hold_s > 0.0 and max_m_s2 > 0.0):
            raise ValueError("the window, hold time and bound must all be > 0")
        self.window_s = window_s
        self.hold_s = hold_s
        self.max_m_s2 = max_m_s2
        self.bound_m_s2 = 0.0
        self.mean_error_ned_m_s2 = np.zeros(3)  # the last window's e_bar
        # (t, v, a_model, integral of a_model from the first sample to t)
        self._samples: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()

    def reset(self) -> None:
        """Forget the window and the bound (the app takes over anew)."""
        self._samples.clear()
        self.bound_m_s2 = 0.0
        self.mean_error_ned_m_s2 = np.zeros(3)

    def update(self, t_s: float, velocity_ned: np.ndarray, a_model_ned: np.ndarray) -> float:
        """One odometry sample: its time, velocity and the model's acceleration then."""
        v = np.asarray(velocity_ned, dtype=np.float64)
        a = np.asarray(a_model_ned, dtype=np.float64)
        if not (math.isfinite(t_s) and np.isfinite(v).all() and np.isfinite(a).all()):
            return self.bound_m_s2
        samples = self._samples
        if samples and not 0.0 < t_s - samples[-1][0] <= MAX_SAMPLE_GAP_S:
            samples.clear()
        if samples:
            t_last, _, a_last, integral_last = samples[-1]
            dt = t_s - t_last
            integral = integral_last + 0.5 * (a + a_last) * dt
            decay = math.exp(-dt / self.hold_s)
        else:
            integral, decay = np.zeros(3), 1.0
        samples.append((t_s, v, a, integral))
        while len(samples) > 2 and t_s - samples[1][0] >= self.window_s:
            samples.popleft()
        t0, v0, _, integral0 = samples[0]
        span = t_s - t0
        held = self.bound_m_s2 * decay
        if span >= 0.8 * self.window_s:
            self.mean_error_ned_m_s2 = (v - v0 - (integral - integral0)) / span
            held = max(held, float(np.linalg.norm(self.mean_error_ned_m_s2)))
        self.bound_m_s2 = min(held, self.max_m_s2)
        return self.bound_m_s2


def settled_distance_m(
    accel_error_m_s2: float,
    speed_error_m_s: float,
    offset: float,
    poles: tuple[float, float],
    class_k,
    eps_m: float,
) -> float:
    """Where a vehicle pushed at a surface comes to rest, by the chain (docs/design.md, "One
    robust barrier"). The errors are what the barrier does not cover, away from the surface:
    ``accel_error_m_s2`` the model's acceleration error less ``delta_a``, ``speed_error_m_s``
    the velocity the prediction over the actuation lag gets from it less ``delta_v`` (the
    lag times the uncovered acceleration error); ``offset`` is the composite's soft-min offset
    ``nu2 - h1`` as flown, ``poles`` (P0, P1) and ``class_k`` (16)'s function of h1.

    At rest the chain sees ``d = r n``, ``v = s n``, ``a = e n`` (n away from the surface):
    ``nu1 = 2 r s + P0 nu0``, ``nu2 = 2 s^2 + 2 r e + 2 P0 r s + P1 nu1``, ``h1 = nu2 - offset``,
    and since nothing moves, the QP's row met with equality is ``class_k(h1) = -Lf nu2`` with
    ``Lf nu2 = 6 s e + 2 P0 (s^2 + r e) + P1 (2 s^2 + 2 r e + 2 P0 r s)`` (14), eq. (16) at rest.
    """
    from scipy.optimize import brentq

    p0, p1 = poles
    e, s = accel_error_m_s2, speed_error_m_s

    def residual(r: float) -> float:
        nu0 = r * r - eps_m**2
        nu1 = 2.0 * r * s + p0 * nu0
        nu2 = 2.0 * s * s + 2.0 * r * e + 2.0 * p0 * r * s + p1 * nu1
        lf = 6.0 * s * e + 2.0 * p0 * (s * s + r * e) + p1 * (2.0 * s * s + 2.0 * r * e
                                                               + 2.0 * p0 * r * s)  # fmt: skip
        return class_k(nu2 - offset) + lf

    return float(brentq(residual, 1e-3, 50.0))
