"""The safety filter QP (23): optimality against an exact solver, relaxation, robustness."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.filter import (
    COLLISION,
    RATE_BOUNDS,
    THRUST_BARRIER,
    THRUST_BOUNDS,
    InvalidInputError,
    SafetyFilter,
)
from companion.core.model import InvalidStateError, VehicleState
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams, FilterParams, ParameterError

from .exact_qp import solve_exact
from .strategies import near_obstacle_offsets, states, u_input

CBF = CBFParams()
DT = 0.01


def class_k(fp: FilterParams, h1: float) -> float:
    """(16)'s class-K function as docs/design.md, "Recovery" writes it."""
    if fp.alpha1_recovery is None or h1 >= fp.recovery_below_h1:
        return fp.alpha1 * h1
    return fp.alpha1 * h1 + (fp.alpha1_recovery - fp.alpha1) * (h1 - fp.recovery_below_h1)


def rows_of(result, state, fp: FilterParams, kept):
    """The QP rows (A, lo, hi) the filter had in force, rebuilt from its diagnostics."""
    A, lo, hi = [], [], []
    if COLLISION in kept:
        A.append(result.Lg_h1)
        lo.append(-result.Lf_h1 - class_k(fp, result.h1))
        hi.append(np.inf)
    if THRUST_BARRIER in kept:
        A.append([0, 0, 0, 1.0])
        lo.append(-fp.alpha2 * (state.thrust_n - fp.eps_T_n))
        hi.append(np.inf)
    if RATE_BOUNDS in kept:
        for k, limit in enumerate(fp.rate_limit_rad_s):
            row = np.zeros(4)
            row[k] = 1.0
            A.append(row)
            lo.append(-limit)
            hi.append(limit)
    if THRUST_BOUNDS in kept:
        t_min, t_max = fp.thrust_limits_n
        A.append([0, 0, 0, 1.0])
        lo.append((t_min - state.thrust_n) / DT)
        hi.append((t_max - state.thrust_n) / DT)
    return np.array(A, dtype=float), np.array(lo), np.array(hi)


filter_params = st.builds(
    FilterParams,
    rate_limit_rad_s=st.one_of(st.none(), st.just((2.0, 2.0, 1.0)), st.just((0.3, 0.3, 0.3))),
    thrust_limits_n=st.one_of(st.none(), st.just((2.0, 60.0))),
)


@settings(max_examples=200, deadline=None)
@given(
    state=states(),
    offsets=near_obstacle_offsets(max_n=60),
    u_ref=u_input,
    fp=filter_params,
)
def test_osqp_answer_is_the_exact_optimum(state, offsets, u_ref, fp):
    filt = SafetyFilter(CBF, fp)
    obstacles = ObstacleSet.from_points(state.position_ned + offsets)
    result = filt.step(state, u_ref, obstacles, DT)
    assert np.isfinite(result.u_safe).all()
    assert result.max_violation <= fp.constraint_tolerance
    kept = [n for n in (COLLISION, THRUST_BARRIER, RATE_BOUNDS, THRUST_BOUNDS)]
    kept = [n for n in kept if n not in result.relaxed]
    if fp.rate_limit_rad_s is None:
        kept.remove(RATE_BOUNDS)
    if fp.thrust_limits_n is None:
        kept.remove(THRUST_BOUNDS)
    A, lo, hi = rows_of(result, state, fp, kept)
    W = np.array(fp.weights)
    # Every kept constraint holds to the tolerance.
    Au = A @ result.u_safe
    assert np.all(Au >= lo - fp.constraint_tolerance)
    assert np.all(Au <= hi + fp.constraint_tolerance)
    exact = solve_exact(W, u_ref, A, lo, hi)
    assert exact is not None, "the filter kept constraints that cannot all hold"
    scale = 1.0 + np.abs(exact).max()
    assert np.abs(result.u_safe - exact).max() <= 1e-6 * scale
    if not result.relaxed:
        assert result.solver_status in ("inactive", "solved")
    assert result.qp_cost == pytest.approx(float((result.intervention**2 * W).sum()))


def wall_ahead(distance: float) -> ObstacleSet:
    """A 4 m x 4 m wall of points, 0.2 m apart, centred on (distance, 0, -1.3)."""
    ys, zs = np.meshgrid(np.arange(-2, 2.01, 0.2), np.arange(-3.3, 0.71, 0.2))
    points = np.column_stack((np.full(ys.size, distance), ys.ravel(), zs.ravel()))
    return ObstacleSet.from_points(points)


HOVER_T = CBF.mass * CBF.g


def test_inactive_when_far_from_everything():
    filt = SafetyFilter(CBF, FilterParams())
    state = VehicleState(np.array([0, 0, -1.3]), np.zeros(3), np.eye(3), HOVER_T)
    u_ref = np.array([0.1, -0.1, 0.2, 1.0])
    result = filt.step(state, u_ref, wall_ahead(30.0), DT)
    np.testing.assert_array_equal(result.u_safe, u_ref)
    assert result.solver_status == "inactive"
    assert result.active == ()
    assert result.qp_cost == 0.0


def test_an_eps_margin_is_the_same_filter_with_a_larger_eps():
    state = VehicleState(np.array([0, 0, -1.3]), np.array([1.0, 0, 0]), np.eye(3), HOVER_T)
    u_ref = np.array([0.0, -0.2, 0.0, 0.5])
    margined = SafetyFilter(CBF, FilterParams()).step(
        state, u_ref, wall_ahead(1.2), DT, eps_margin_m=0.4
    )
    larger = SafetyFilter(replace(CBF, eps=CBF.eps + 0.4), FilterParams()).step(
        state, u_ref, wall_ahead(1.2), DT
    )
    np.testing.assert_allclose(margined.u_safe, larger.u_safe)
    assert margined.nu0_min == larger.nu0_min
    plain = SafetyFilter(CBF, FilterParams()).step(state, u_ref, wall_ahead(1.2), DT)
    assert plain.nu0_min > margined.nu0_min  # the margin is felt
    with pytest.raises(InvalidInputError):
        SafetyFilter(CBF, FilterParams()).step(
            state, u_ref, wall_ahead(1.2), DT, eps_margin_m=math.inf
        )


def test_brakes_for_a_wall_by_pitching_up():
    filt = SafetyFilter(CBF, FilterParams())
    state = VehicleState(np.array([0, 0, -1.3]), np.array([2.5, 0, 0]), np.eye(3), HOVER_T)
    result = filt.step(state, np.zeros(4), wall_ahead(2.0), DT)
    assert result.active == (COLLISION,)
    assert result.u_safe[1] > 0.1  # positive pitch rate tilts thrust backwards (FRD)
    assert result.relaxed == ()


def test_rate_bounds_are_given_up_first():
    fp = FilterParams(rate_limit_rad_s=(0.01, 0.01, 0.01))
    filt = SafetyFilter(CBF, fp)
    state = VehicleState(np.array([0, 0, -1.3]), np.array([3.0, 0, 0]), np.eye(3), HOVER_T)
    result = filt.step(state, np.zeros(4), wall_ahead(3.0), DT)
    assert result.relaxed == (RATE_BOUNDS,)
    assert COLLISION in result.active
    assert abs(result.u_safe[1]) > 0.01
    assert result.max_violation <= fp.constraint_tolerance


def test_thrust_barrier_is_given_up_before_the_collision_barrier():
    """The singular configuration of Fig. 1: obstacle straight above on the thrust axis,
    climbing fast with little thrust left: only less thrust helps, and h2 forbids it."""
    fp = FilterParams()
    filt = SafetyFilter(CBF, fp)
    state = VehicleState(np.array([0, 0, -1.3]), np.array([0, 0, -6.0]), np.eye(3), 25.3)
    ceiling = ObstacleSet.from_points(np.array([[0.0, 0.0, -5.3]]))
    result = filt.step(state, np.zeros(4), ceiling, DT)
    assert result.Lg_h1[0] == 0.0 and result.Lg_h1[1] == 0.0  # noqa: PT018 - singular set
    assert result.relaxed == (THRUST_BARRIER,)
    assert result.active == (COLLISION,)
    assert result.u_safe[3] < -fp.alpha2 * (25.3 - fp.eps_T_n)


def test_collision_barrier_is_given_up_last_and_only_when_singular():
    """Symmetric obstacles all around a hovering vehicle: Lg h1 = 0 and h1 < 0, so (16)
    cannot hold; the filter relaxes it alone and still keeps the thrust barrier and bounds."""
    fp = FilterParams(rate_limit_rad_s=(2.0, 2.0, 2.0))
    filt = SafetyFilter(CBF, fp)
    offsets = 0.6 * np.vstack((np.eye(3), -np.eye(3)))
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), HOVER_T)
    u_ref = np.array([5.0, 0.0, 0.0, -500.0])
    result = filt.step(state, u_ref, ObstacleSet.from_points(offsets), DT)
    assert result.h1 < 0.0
    assert np.abs(result.Lg_h1).max() < 1e-12
    assert result.relaxed == (COLLISION,)
    assert result.u_safe[0] == pytest.approx(2.0, abs=1e-6)
    assert result.u_safe[3] >= -fp.alpha2 * (HOVER_T - fp.eps_T_n) - 1e-6
    assert np.isfinite(result.u_safe).all()


def test_empty_obstacle_set_keeps_only_the_thrust_barrier():
    fp = FilterParams()
    filt = SafetyFilter(CBF, fp)
    state = VehicleState(np.zeros(3), np.array([3.0, 0, 0]), np.eye(3), 10.0)
    u_ref = np.array([0.0, 0.0, 0.0, -100.0])
    result = filt.step(state, u_ref, ObstacleSet.empty(), DT)
    assert result.active == (THRUST_BARRIER,)
    assert result.h1 == math.inf
    assert result.u_safe[3] == pytest.approx(-fp.alpha2 * (10.0 - fp.eps_T_n), abs=1e-7)
    np.testing.assert_allclose(result.u_safe[:3], 0.0, atol=1e-9)


def test_thrust_bounds_limit_the_next_command():
    fp = FilterParams(thrust_limits_n=(2.0, 30.0))
    filt = SafetyFilter(CBF, fp)
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), 29.0)
    result = filt.step(state, np.array([0, 0, 0, 500.0]), ObstacleSet.empty(), DT)
    assert result.active == (THRUST_BOUNDS,)
    assert 29.0 + result.u_safe[3] * DT == pytest.approx(30.0, abs=1e-6)


@pytest.mark.parametrize(
    "bad",
    [
        {"position_ned": np.array([np.nan, 0, 0])},
        {"velocity_ned": np.array([0, np.inf, 0])},
        {"R_body_to_ned": np.full((3, 3), np.nan)},
        {"R_body_to_ned": 2.0 * np.eye(3)},
        {"thrust_n": math.nan},
        {"position_ned": np.array([1e9, 0, 0])},
    ],
)
def test_invalid_state_is_an_error_the_caller_sees(bad):
    filt = SafetyFilter(CBF, FilterParams())
    fields = {
        "position_ned": np.zeros(3),
        "velocity_ned": np.zeros(3),
        "R_body_to_ned": np.eye(3),
        "thrust_n": HOVER_T,
    }
    fields.update(bad)
    with pytest.raises(InvalidStateError):
        filt.step(VehicleState(**fields), np.zeros(4), wall_ahead(3.0), DT)


@pytest.mark.parametrize(
    ("u_ref", "dt"),
    [
        (np.array([np.nan, 0, 0, 0]), DT),
        (np.zeros(3), DT),
        (np.zeros(4), 0.0),
        (np.zeros(4), math.nan),
    ],
)
def test_invalid_input_is_an_error(u_ref, dt):
    filt = SafetyFilter(CBF, FilterParams())
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), HOVER_T)
    with pytest.raises(InvalidInputError):
        filt.step(state, u_ref, ObstacleSet.empty(), dt)


@settings(max_examples=150, deadline=None)
@given(
    state=states(),
    u_ref=u_input,
    n=st.sampled_from([0, 1, 3, 400, 5000]),
    nan_rows=st.integers(0, 5),
    seed=st.integers(0, 2**31 - 1),
    kappa=st.sampled_from([20.0, 1000.0]),
    fp=filter_params,
)
def test_never_nan_never_raises_on_valid_state(state, u_ref, n, nan_rows, seed, kappa, fp):
    rng = np.random.default_rng(seed)
    points = state.position_ned + rng.uniform(-6, 6, size=(n, 3))
    if nan_rows and n:
        points[rng.integers(0, n, size=nan_rows)] = np.nan
    filt = SafetyFilter(CBFParams(kappa=kappa), fp)
    result = filt.step(state, u_ref, ObstacleSet.from_points(points), DT)
    assert np.isfinite(result.u_safe).all()
    assert result.max_violation <= fp.constraint_tolerance
    assert np.isfinite(result.h2)
    assert result.dropped_obstacles == (np.isnan(points).any(axis=1).sum() if n else 0)


def test_compute_time_comes_from_the_injected_timer():
    ticks = iter([10.0, 10.25])
    filt = SafetyFilter(CBF, FilterParams(), timer=lambda: next(ticks))
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), HOVER_T)
    result = filt.step(state, np.zeros(4), ObstacleSet.empty(), DT)
    assert result.compute_time_s == 0.25


def test_public_and_extension_osqp_paths_agree():
    state = VehicleState(np.array([0, 0, -1.3]), np.array([2.5, 0.3, 0.2]), np.eye(3), HOVER_T)
    fp = FilterParams(rate_limit_rad_s=(1.0, 1.0, 1.0))
    fast = SafetyFilter(CBF, fp, use_osqp_extension=True)
    slow = SafetyFilter(CBF, fp, use_osqp_extension=False)
    assert fast._qp.uses_extension
    assert not slow._qp.uses_extension
    for distance in (1.6, 2.0, 3.0):
        a = fast.step(state, np.zeros(4), wall_ahead(distance), DT)
        b = slow.step(state, np.zeros(4), wall_ahead(distance), DT)
        np.testing.assert_allclose(a.u_safe, b.u_safe, atol=1e-9)
        assert a.relaxed == b.relaxed


any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(
    state=states(),
    u_ref=u_input,
    rows=st.lists(st.tuples(any_float, any_float, any_float), min_size=0, max_size=30),
)
def test_arbitrary_obstacle_floats_never_break_the_filter(state, u_ref, rows):
    """Garbage from a broken map (NaN, inf, 1e300, subnormals) is dropped, never propagated."""
    points = np.array(rows, dtype=float).reshape(-1, 3)
    obstacles = ObstacleSet.from_points(points)
    result = SafetyFilter(CBF, FilterParams()).step(state, u_ref, obstacles, DT)
    assert np.isfinite(result.u_safe).all()
    assert result.max_violation <= 1e-6
    valid = np.isfinite(points).all(axis=1) & (np.abs(points) <= 1e6).all(axis=1)
    assert result.n_obstacles == int(valid.sum())
    assert result.dropped_obstacles == len(points) - int(valid.sum())


def test_out_of_range_points_are_dropped_and_counted_apart():
    obstacles = ObstacleSet.from_points(
        np.array([[1e200, 0, 0], [2.0, 0, 0], [np.nan, 1, 1], [0, -2e6, 0]])
    )
    assert obstacles.count == 1
    assert obstacles.dropped_non_finite == 1
    assert obstacles.dropped_out_of_range == 2


@settings(max_examples=100, deadline=None)
@given(
    state=states(),
    offsets=near_obstacle_offsets(max_n=60),
    u_prev_ref=u_input,
    u_ref=u_input,
    smoothing=st.sampled_from([0.5, 4.0, 20.0]),
)
def test_smoothing_is_the_exact_qp_about_the_blend_of_u_ref_and_the_last_answer(
    state, offsets, u_prev_ref, u_ref, smoothing
):
    """With smoothing lambda the answer minimises (u - u_ref)^T P (u - u_ref) + lambda
    (u - u_prev)^T P (u - u_prev) over the same rows; a feasible u_ref is still returned as
    it is (the filter stays minimally invasive)."""
    fp = FilterParams(smoothing=smoothing)
    filt = SafetyFilter(CBF, fp)
    obstacles = ObstacleSet.from_points(state.position_ned + offsets)
    u_prev = filt.step(state, u_prev_ref, obstacles, DT).u_safe
    result = filt.step(state, u_ref, obstacles, DT)
    if result.relaxed:
        return  # the relaxation order is tested without smoothing
    A, lo, hi = rows_of(result, state, fp, [COLLISION, THRUST_BARRIER])
    W = np.array(fp.weights)
    if np.all(A @ u_ref >= lo) and np.all(A @ u_ref <= hi):
        np.testing.assert_array_equal(result.u_safe, u_ref)
        assert result.solver_status == "inactive"
        return
    blend = (u_ref + smoothing * u_prev) / (1.0 + smoothing)
    exact = solve_exact(W, blend, A, lo, hi)
    assert exact is not None
    assert np.abs(result.u_safe - exact).max() <= 1e-6 * (1.0 + np.abs(exact).max())
    assert result.qp_cost == pytest.approx(float((result.intervention**2 * W).sum()))


def test_a_tick_s_acceleration_margin_is_the_barrier_with_that_delta_a():
    """``step(..., accel_margin_m_s2)`` filters as a filter built with that delta_a would, and
    a margin below the configured delta_a changes nothing."""
    state = VehicleState(np.array([0, 0, -1.3]), np.array([1.0, 0, 0]), np.eye(3), HOVER_T)
    wall = wall_ahead(2.5)
    u_ref = np.array([0.0, -0.3, 0.0, 5.0])
    margin = SafetyFilter(CBF, FilterParams()).step(state, u_ref, wall, DT, 2.0)
    built = SafetyFilter(replace(CBF, delta_a=2.0), FilterParams()).step(state, u_ref, wall, DT)
    plain = SafetyFilter(CBF, FilterParams()).step(state, u_ref, wall, DT)
    assert margin.h1 == pytest.approx(built.h1)
    np.testing.assert_allclose(margin.u_safe, built.u_safe, atol=1e-6)
    assert margin.h1 < plain.h1  # the wall taken as accelerating towards the vehicle
    stronger = SafetyFilter(replace(CBF, delta_a=3.0), FilterParams())
    assert stronger.step(state, u_ref, wall, DT, 2.0).h1 == pytest.approx(
        SafetyFilter(replace(CBF, delta_a=3.0), FilterParams()).step(state, u_ref, wall, DT).h1
    )


def test_below_zero_the_collision_row_asks_for_recovery_at_alpha1_recovery():
    """With h1 < 0 (a surface inside the barrier's range, e.g. a wire seen late) the row is
    ``Lg h1 u >= -Lf h1 - alpha1_recovery h1``; with h1 >= 0 the paper's ``alpha1 h1``, so
    nothing changes inside the safe set (core/filter.py, "Recovery")."""
    late = VehicleState(np.array([0, 0, -1.3]), np.array([2.0, 0, 0]), np.eye(3), HOVER_T)
    early = VehicleState(np.array([0, 0, -1.3]), np.array([1.0, 0, 0]), np.eye(3), HOVER_T)
    paper, recovery = FilterParams(), FilterParams(alpha1_recovery=5.0)
    for state, distance_m in ((late, 1.2), (early, 2.2)):
        wall = wall_ahead(distance_m)
        answers = {}
        for fp in (paper, recovery):
            result = SafetyFilter(CBF, fp).step(state, np.zeros(4), wall, DT)
            assert COLLISION in result.active
            assert result.relaxed == ()
            h1_rate = result.Lf_h1 + float(result.Lg_h1 @ result.u_safe)
            answers[fp.alpha1_recovery] = (result.h1, h1_rate, result.u_safe)
        (h1, rate_paper, u_paper), (_, rate_recovery, u_recovery) = answers.values()
        assert (h1 < 0.0) == (state is late)
        if h1 < 0.0:
            assert rate_paper == pytest.approx(-1.0 * h1, rel=1e-5)
            assert rate_recovery == pytest.approx(-5.0 * h1, rel=1e-5)
            assert u_recovery[1] > u_paper[1] > 0.0  # pitches back harder
        else:
            np.testing.assert_array_equal(u_recovery, u_paper)


@pytest.mark.parametrize("bad", [0.5, math.nan, math.inf])
def test_a_recovery_slope_below_alpha1_or_not_finite_is_refused(bad):
    with pytest.raises(ParameterError, match="alpha1_recovery"):
        FilterParams(alpha1=1.0, alpha1_recovery=bad)


@pytest.mark.parametrize(
    ("distance_m", "speed_m_s", "regime"),
    [(2.2, 1.0, "safe"), (2.13, 1.0, "band"), (2.0, 1.0, "below"), (2.0, 1.5, "below")],
)
def test_the_recovery_slope_acts_only_on_h1_below_recovery_below_h1(distance_m, speed_m_s, regime):
    """With ``recovery_below_h1`` b < 0 the class-K function is ``alpha1 h1`` down to b and
    ``alpha1 h1 + (alpha1_recovery - alpha1)(h1 - b)`` below it: continuous, increasing, and
    the paper's while the filter rides the boundary a little below zero."""
    state = VehicleState(np.array([0, 0, -1.3]), np.array([speed_m_s, 0, 0]), np.eye(3), HOVER_T)
    wall = wall_ahead(distance_m)
    banded = FilterParams(alpha1_recovery=5.0, recovery_below_h1=-0.5)
    result = SafetyFilter(CBF, banded).step(state, np.zeros(4), wall, DT)
    paper = SafetyFilter(CBF, FilterParams()).step(state, np.zeros(4), wall, DT)
    assert result.h1 == pytest.approx(paper.h1)
    assert regime == ("safe" if result.h1 >= 0 else "band" if result.h1 >= -0.5 else "below")
    assert COLLISION in result.active
    h1_rate = result.Lf_h1 + float(result.Lg_h1 @ result.u_safe)
    if regime == "below":
        assert h1_rate == pytest.approx(-result.h1 - 4.0 * (result.h1 + 0.5), rel=1e-5)
    else:
        np.testing.assert_array_equal(result.u_safe, paper.u_safe)
        assert h1_rate == pytest.approx(-result.h1, rel=1e-5, abs=1e-9)


def test_the_recovery_threshold_must_not_be_above_zero():
    with pytest.raises(ParameterError, match="recovery_below_h1"):
        FilterParams(alpha1_recovery=5.0, recovery_below_h1=0.1)
