"""The clearance from which the filter leaves a straight pass alone (docs/design.md, "How close
a pilot may pass"): c_pass(v) = sqrt(eps^2 + v^2 T^2), T^2 = 1/P0^2 + 1/P1^2 + 1/alpha1^2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core.filter import SafetyFilter
from companion.core.model import VehicleState
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams, FilterParams

POLES = [(3.0, 2.0, 1.0), (3.0, 1.5, 1.0), (4.0, 3.0, 3.0), (3.0, 3.0, 3.0), (5.0, 4.0, 5.0)]


def c_pass(poles: tuple[float, float, float], speed: float, eps: float = 0.5) -> float:
    return math.sqrt(eps**2 + speed**2 * sum(1.0 / p**2 for p in poles))


def changed_ticks(poles, speed: float, clearance: float, gamma: float) -> int:
    """Ticks of a straight level pass at ``speed`` and ``clearance`` from one point, at hover
    thrust and zero input (the vehicle keeps its velocity), on which the filter changes it."""
    p0, p1, alpha1 = poles
    cbf = CBFParams(p0=-p0, p1=-p1, gamma=gamma, sectors=1)
    safety = SafetyFilter(cbf, FilterParams(alpha1=alpha1))
    obstacle = ObstacleSet.from_points([[0.0, clearance, 0.0]])
    hover = cbf.mass * cbf.g
    changed = 0
    for north in np.arange(-15.0, 15.0, 0.01):
        state = VehicleState.create([north, 0.0, 0.0], [speed, 0.0, 0.0], np.eye(3), hover)
        result = safety.step(state, np.zeros(4), obstacle, 0.01)
        changed += bool(np.linalg.norm(result.intervention) > 1e-9)
    return changed


@pytest.mark.parametrize("poles", POLES)
@pytest.mark.parametrize("speed", [1.5, 3.0])
def test_a_pass_beyond_c_pass_is_left_alone_and_one_inside_it_is_not(poles, speed) -> None:
    """Exactly so where tanh(nu2 / gamma) is linear (a large gamma)."""
    edge = c_pass(poles, speed)
    assert changed_ticks(poles, speed, 1.02 * edge, gamma=1e4) == 0
    assert changed_ticks(poles, speed, 0.9 * edge, gamma=1e4) > 0


@pytest.mark.parametrize("poles", [(4.0, 3.0, 3.0), (3.0, 3.0, 3.0)])
@pytest.mark.parametrize("speed", [1.5, 3.0])
def test_the_products_gamma_keeps_c_pass_for_fast_poles(poles, speed) -> None:
    """gamma 40 saturates nu2 only beyond what these poles reach near c_pass (the paper's
    slow poles at 3 m/s reach nu2 ~ 50 there: its tanh then loosens the pass)."""
    edge = c_pass(poles, speed)
    assert changed_ticks(poles, speed, 1.02 * edge, gamma=40.0) == 0
    assert changed_ticks(poles, speed, 0.9 * edge, gamma=40.0) > 0
