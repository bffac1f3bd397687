"""The chain's head-on braking (core/braking.py) against the filter itself, and the rate
bounds it needs (docs/design.md, "Input bounds that keep feasibility")."""

from __future__ import annotations

import numpy as np
import pytest

from companion.core.braking import braking_distance_m, head_on_braking
from companion.core.filter import RATE_BOUNDS, SafetyFilter
from companion.core.model import VehicleState, propagate
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams, FilterParams

EPS_M = 0.5
DT_S = 0.005


def brake_with_the_filter(poles, speed: float, rate_limit: float | None = None) -> dict:
    """Model (9) flown level at ``speed`` at one point with zero input (it keeps its
    velocity), the filter in the loop; gamma large, so that tanh is linear."""
    p0, p1, alpha1 = poles
    cbf = CBFParams(p0=-p0, p1=-p1, gamma=1e4, sectors=1, eps=EPS_M)
    limits = None if rate_limit is None else (rate_limit,) * 3
    safety = SafetyFilter(cbf, FilterParams(alpha1=alpha1, rate_limit_rad_s=limits))
    obstacle = ObstacleSet.from_points([[0.0, 0.0, 0.0]])
    start = braking_distance_m(speed, poles, EPS_M) + 1.0
    state = VehicleState.create([-start, 0.0, 0.0], [speed, 0.0, 0.0], np.eye(3), cbf.mass * cbf.g)
    first, peak_rate, rate_relaxed, velocities = None, 0.0, 0, []
    for _ in range(int(12.0 / DT_S)):
        result = safety.step(state, np.zeros(4), obstacle, DT_S)
        if first is None and np.linalg.norm(result.intervention) > 1e-9:
            first = float(np.linalg.norm(state.position_ned))
        assert not any(r.startswith("collision") for r in result.relaxed)
        rate_relaxed += RATE_BOUNDS in result.relaxed
        peak_rate = max(peak_rate, float(np.abs(result.u_safe[:3]).max()))
        state = propagate(state, result.u_safe, DT_S, cbf.mass, cbf.g)
        velocities.append(state.velocity_ned)
        assert np.linalg.norm(state.position_ned) > EPS_M
    decel = np.abs(np.diff(np.array(velocities), axis=0)).max() / DT_S
    return {"first": first, "peak_rate": peak_rate, "decel": decel, "rate_relaxed": rate_relaxed}


@pytest.mark.parametrize("poles", [(3.0, 1.5, 1.0), (4.0, 3.0, 3.0), (5.0, 4.0, 5.0)])
@pytest.mark.parametrize("speed", [1.5, 3.0])
def test_the_filter_brakes_where_and_as_hard_as_the_derivation_says(poles, speed) -> None:
    demand = head_on_braking(speed, poles, EPS_M)
    flown = brake_with_the_filter(poles, speed)
    assert flown["first"] == pytest.approx(demand.distance_m, abs=speed * DT_S + 1e-3)
    assert flown["peak_rate"] == pytest.approx(demand.peak_rate_rad_s(9.81), rel=0.03)
    assert flown["decel"] == pytest.approx(demand.peak_decel_m_s2, rel=0.02)


def test_rate_bounds_above_the_demand_never_bind_and_below_it_they_do() -> None:
    poles, speed = (4.0, 3.0, 3.0), 3.0
    need = head_on_braking(speed, poles, EPS_M).peak_rate_rad_s(9.81)
    assert brake_with_the_filter(poles, speed, 1.1 * need)["rate_relaxed"] == 0
    # Below it, the rate bounds are what gives (first in the relaxation order), never the
    # collision row (brake_with_the_filter asserts it) nor eps.
    assert brake_with_the_filter(poles, speed, 0.8 * need)["rate_relaxed"] > 0


def test_px4s_default_rate_limits_leave_braking_room_to_spare() -> None:
    """MC_ROLLRATE_MAX 220 deg/s against what the chain asks at the operator's top speeds."""
    px4_limit = np.radians(220.0)
    for poles in [(3.0, 1.5, 1.0), (4.0, 3.0, 3.0)]:
        for speed in (1.5, 3.0, 5.0):
            assert head_on_braking(speed, poles, EPS_M).peak_rate_rad_s(9.81) < 0.25 * px4_limit


def test_braking_distance_is_the_root_where_the_condition_binds() -> None:
    poles, speed = (3.0, 1.5, 1.0), 1.5
    d = braking_distance_m(speed, poles, EPS_M)
    p0, p1, a1 = poles
    s1, s2, s3 = p0 + p1 + a1, p0 * p1 + p1 * a1 + a1 * p0, p0 * p1 * a1
    assert s3 * (d * d - EPS_M**2) - 2 * s2 * d * speed + 2 * s1 * speed**2 == pytest.approx(0.0)
    with pytest.raises(ValueError, match="poles and eps"):
        head_on_braking(speed, (3.0, 0.0, 1.0), EPS_M)
