"""The thrust barrier of the paper, eqs. (18)-(19).

``h2 = T - eps_T`` keeps the thrust positive (attitude authority needs it); since ``T' = tau``,
``Lf h2 = 0`` and ``Lg h2 = [0, 0, 0, 1]``, and condition (19) reads ``tau >= -alpha2 h2``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

LG_H2 = np.array([0.0, 0.0, 0.0, 1.0])
LG_H2.setflags(write=False)


class ThrustBarrierValue(NamedTuple):
    h: float
    Lf_h: float
    Lg_h: np.ndarray
    lower_bound_tau: float  # b2 of (19): tau >= -alpha2 h2 - Lf h2


def thrust_barrier(thrust_n: float, eps_T_n: float, alpha2: float) -> ThrustBarrierValue:
    """h2 of (18) and the right-hand side b2 of (19)."""
    h2 = float(thrust_n) - eps_T_n
    return ThrustBarrierValue(h=h2, Lf_h=0.0, Lg_h=LG_H2, lower_bound_tau=-alpha2 * h2)
