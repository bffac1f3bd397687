"""What the chain asks of the vehicle to brake head on: the demand the input bounds must meet.

With linear class-K functions, (16) on nu2 of (14) is the chain condition

    (D + alpha1)(D + P1)(D + P0) nu0 >= 0,     nu0 = |d|^2 - eps^2,   D = d/dt

(docs/design.md, "How close a pilot may pass"). A vehicle flying at ``v`` straight at a point,
level and unaccelerated, first meets it with equality at ``D_brake``, the larger root of

    P0 P1 alpha1 (D^2 - eps^2) - 2 s2 D v + 2 s1 v^2 = 0,
    s1 = P0 + P1 + alpha1,   s2 = P0 P1 + P1 alpha1 + alpha1 P0

(nu0' = -2 D v, nu0'' = 2 v^2, nu0''' = 0 there). From then on the QP rides the boundary, and
the vehicle flies the chain's own braking: the linear ODE ``(D + alpha1)(D + P1)(D + P0) nu0 =
0`` from ``(nu0, nu0', nu0'') = (D_brake^2 - eps^2, -2 D_brake v, 2 v^2)``, whose solution is
``exp(M t)`` of its companion matrix M (any poles, repeated ones included). The distance
``r = sqrt(nu0 + eps^2)`` then has, from ``nu0 + eps^2 = r^2`` differentiated thrice,

    r'   = nu0' / (2 r)
    r''  = (nu0'' / 2 - r'^2) / r                      the deceleration flown
    r''' = (nu0''' / 2 - 3 r' r'') / r                 the jerk flown

A level multicopter makes horizontal jerk by tilting, ``j = (T/m) Omega`` with ``T >= m g``
while it brakes, so the body rate the braking needs is at most ``max |r'''| / g``; vertically
it is the thrust rate, ``tau = m r'''``, and the deceleration ``m r''`` of thrust beyond or
below hover. These are what the rate bounds (PX4's ``MC_*RATE_MAX``) and the thrust range
must leave room for: a box that holds them keeps (16) feasible all along a head-on braking,
so the collision rows need never be given up there (docs/design.md, "Input bounds").
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm


class BrakingDemand(NamedTuple):
    """The chain's head-on braking from ``speed_m_s`` (module docstring)."""

    speed_m_s: float
    distance_m: float  # D_brake: where (16) first binds
    peak_decel_m_s2: float  # max r''
    peak_jerk_m_s3: float  # max |r'''|

    def peak_rate_rad_s(self, g: float) -> float:
        """The body rate that makes the peak jerk by tilting, thrust at least ``m g``."""
        return self.peak_jerk_m_s3 / g


def braking_distance_m(speed_m_s: float, poles: tuple[float, float, float], eps_m: float) -> float:
    """D_brake of the module docstring: the distance at which head-on braking begins."""
    p0, p1, alpha1 = poles
    s1, s2, s3 = p0 + p1 + alpha1, p0 * p1 + p1 * alpha1 + alpha1 * p0, p0 * p1 * alpha1
    b = -2.0 * s2 * speed_m_s
    c = -s3 * eps_m**2 + 2.0 * s1 * speed_m_s**2
    return (-b + math.sqrt(b * b - 4.0 * s3 * c)) / (2.0 * s3)


def head_on_braking(
    speed_m_s: float,
    poles: tuple[float, float, float],
    eps_m: float,
    step_s: float = 1e-3,
    duration_s: float | None = None,
) -> BrakingDemand:
    """The braking the chain with poles ``(P0, P1, alpha1)`` (all > 0) flies from
    ``speed_m_s`` head on, sampled every ``step_s`` until it has settled."""
    if min(poles) <= 0.0 or speed_m_s < 0.0 or eps_m <= 0.0:
        raise ValueError("poles and eps must be > 0 and the speed >= 0")
    p0, p1, alpha1 = poles
    s1, s2, s3 = p0 + p1 + alpha1, p0 * p1 + p1 * alpha1 + alpha1 * p0, p0 * p1 * alpha1
    distance = braking_distance_m(speed_m_s, poles, eps_m)
    companion = np.array(((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (-s3, -s2, -s1)))
    step = expm(companion * step_s)
    n = math.ceil((duration_s or 12.0 / min(poles)) / step_s)
    z = np.empty((n, 3))
    z[0] = (distance**2 - eps_m**2, -2.0 * distance * speed_m_s, 2.0 * speed_m_s**2)
    for k in range(1, n):
        z[k] = step @ z[k - 1]
    nu0, nu0_d, nu0_dd = z.T
    nu0_ddd = -s3 * nu0 - s2 * nu0_d - s1 * nu0_dd
    r = np.sqrt(np.maximum(nu0 + eps_m**2, 1e-12))
    r_d = nu0_d / (2.0 * r)
    r_dd = (0.5 * nu0_dd - r_d**2) / r
    r_ddd = (0.5 * nu0_ddd - 3.0 * r_d * r_dd) / r
    return BrakingDemand(
        speed_m_s=speed_m_s,
        distance_m=distance,
        peak_decel_m_s2=float(max(r_dd.max(), 0.0)),
        peak_jerk_m_s3=float(np.abs(r_ddd).max()),
    )
