"""One composite per sector (core/cbf.py, ``sector_cbfs``) and its rows in the QP.

The failure they answer: in a window (sill below, lintel above) the paper's single h1 has
Lg h1 ~ 0, the singular set of Prop. 1, and the QP's answer there flew the vehicle into the
lintel (docs/design.md, "Sectors").
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.cbf import SECTOR_NAMES, composite_cbf, nu_chain, sector_cbfs
from companion.core.filter import COLLISION, SafetyFilter
from companion.core.frames import rotation_from_euler_frd
from companion.core.model import VehicleState
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams, FilterParams, ParameterError

from .exact_qp import solve_exact
from .strategies import near_obstacle_offsets, state_args, states, u_input

CBF6 = CBFParams(p1=-1.5, kappa=50.0, sectors=6)
FP = FilterParams()
DT = 0.01
M_G = CBF6.mass * CBF6.g


def plane(z_m: float, half_m: float = 1.5, step_m: float = 0.2) -> np.ndarray:
    """A horizontal square of points at NED height z, centred over the origin."""
    g = np.arange(-half_m, half_m + 1e-9, step_m)
    n, e = np.meshgrid(g, g)
    return np.column_stack((n.ravel(), e.ravel(), np.full(n.size, z_m)))


def hovering(z_m: float, vz_m_s: float = 0.0) -> VehicleState:
    return VehicleState(np.array([0.0, 0.0, z_m]), np.array([0.0, 0.0, vz_m_s]), np.eye(3), M_G)


def window(sill_below_m: float, lintel_above_m: float, z_m: float = -2.6) -> np.ndarray:
    return np.vstack((plane(z_m + sill_below_m), plane(z_m - lintel_above_m)))


def test_sectors_must_be_one_or_six():
    for bad in (0, 2, 7, True):
        with pytest.raises(ParameterError):
            CBFParams(sectors=bad)


def test_a_set_in_one_sector_is_the_papers_h1_there():
    state = hovering(-1.3)
    east, down = np.meshgrid(np.linspace(-1, 1, 11), np.linspace(-2.3, -0.3, 11))
    wall = np.column_stack((np.full(121, 2.0), east.ravel(), down.ravel()))
    obstacles = ObstacleSet.from_points(wall)
    values = sector_cbfs(*state_args(state), obstacles, CBF6)
    whole = composite_cbf(*state_args(state), obstacles, CBF6)
    north = values[SECTOR_NAMES.index("north")]
    assert north.n_obstacles == 121
    assert north.h == pytest.approx(whole.h, rel=1e-12)
    assert north.Lf_h == pytest.approx(whole.Lf_h, rel=1e-12)
    np.testing.assert_allclose(north.Lg_h, whole.Lg_h, rtol=1e-12, atol=1e-15)
    assert all(v.h == math.inf for k, v in enumerate(values) if SECTOR_NAMES[k] != "north")


@settings(max_examples=100, deadline=None)
@given(state=states(), offsets=near_obstacle_offsets(max_n=80))
def test_every_row_nonnegative_means_every_nu2_nonnegative(state, offsets):
    """h_k <= gamma min tanh(nu2_i / gamma) over sector k: the paper's guarantee per row."""
    points = state.position_ned + offsets
    obstacles = ObstacleSet.from_points(points)
    values = sector_cbfs(*state_args(state), obstacles, CBF6)
    assert sum(v.n_obstacles for v in values) == len(points)
    nu2 = nu_chain(*state_args(state), points, CBF6).nu2
    towards = points - state.position_ned
    labels = np.argmax(np.concatenate((towards.T, -towards.T)), axis=0)
    for k, value in enumerate(values):
        mine = nu2[labels == k]
        assert value.n_obstacles == mine.size
        if mine.size:
            bound = CBF6.gamma * math.tanh(mine.min() / CBF6.gamma)
            assert value.h <= bound + 1e-9 * (1.0 + abs(bound))


@settings(max_examples=100, deadline=None)
@given(
    state=states(),
    offsets=near_obstacle_offsets(max_n=80),
    delta=st.sampled_from([(0.0, 0.0), (0.3, 0.5)]),
)
def test_each_sector_is_the_papers_composite_of_its_own_points(state, offsets, delta):
    """The one-pass per-sector sums agree with h1 (15)-(17) evaluated on each sector's
    points alone, margins included."""
    params = replace(CBF6, delta_v=delta[0], delta_a=delta[1])
    points = state.position_ned + offsets
    values = sector_cbfs(*state_args(state), ObstacleSet.from_points(points), params)
    towards = points - state.position_ned
    labels = np.argmax(np.concatenate((towards.T, -towards.T)), axis=0)
    for k, value in enumerate(values):
        mine = points[labels == k]
        if not mine.size:
            continue
        alone = composite_cbf(*state_args(state), mine, params)
        assert value.h == pytest.approx(alone.h, rel=1e-9, abs=1e-9)
        assert value.Lf_h == pytest.approx(alone.Lf_h, rel=1e-7, abs=1e-7)
        np.testing.assert_allclose(value.Lg_h, alone.Lg_h, rtol=1e-7, atol=1e-9)
        assert value.nu2_min == pytest.approx(alone.nu2_min, rel=1e-12, abs=1e-12)


def test_a_window_cancels_the_papers_gradient_but_not_the_sectors():
    """Midway between sill and lintel the paper's h1 has no thrust column at all (the
    singular set); each sector's row has one, of opposite signs."""
    state = hovering(-2.6)
    obstacles = ObstacleSet.from_points(window(0.8, 0.8))
    whole = composite_cbf(*state_args(state), obstacles, CBF6)
    values = sector_cbfs(*state_args(state), obstacles, CBF6)
    up, down = values[SECTOR_NAMES.index("up")], values[SECTOR_NAMES.index("down")]
    # Thrust moves the vehicle towards the lintel: its row wants less, the sill's more.
    assert up.Lg_h[3] < 0.0 < down.Lg_h[3]
    assert abs(whole.Lg_h[3]) < 1e-9 * abs(up.Lg_h[3])


def rows_of_sectors(state, obstacles, fp, params=CBF6):
    """Every collision row the filter with six sectors has in force, and the thrust barrier."""
    A, lo = [], []
    for value in sector_cbfs(*state_args(state), obstacles, params):
        if value.n_obstacles:
            A.append(value.Lg_h)
            lo.append(-value.Lf_h - fp.alpha1 * value.h)
    A.append([0.0, 0.0, 0.0, 1.0])
    lo.append(-fp.alpha2 * (state.thrust_n - fp.eps_T_n))
    return np.array(A), np.array(lo), np.full(len(lo), np.inf)


@pytest.mark.parametrize("tau_ref", [300.0, -300.0])
def test_in_a_window_both_surfaces_bound_the_thrust_rate(tau_ref):
    """The climb the reference asks for into the lintel (and the dive onto the sill) is cut
    to what both rows allow, with nothing given up; the single h1 lets either through."""
    state = hovering(-2.6)
    obstacles = ObstacleSet.from_points(window(1.0, 1.0))
    u_ref = np.array([0.0, 0.0, 0.0, tau_ref])
    result = SafetyFilter(CBF6, FP).step(state, u_ref, obstacles, DT)
    assert result.relaxed == ()
    A, lo, hi = rows_of_sectors(state, obstacles, FP)
    assert np.all(A @ result.u_safe >= lo - 1e-6)
    exact = solve_exact(np.array(FP.weights), u_ref, A, lo, hi)
    np.testing.assert_allclose(result.u_safe, exact, atol=1e-5 * (1 + np.abs(exact).max()))
    assert abs(result.u_safe[3]) < 0.5 * abs(tau_ref)
    if tau_ref > 0.0:  # (below, the thrust barrier T >= eps_T cuts the dive either way)
        paper = SafetyFilter(replace(CBF6, sectors=1), FP).step(state, u_ref, obstacles, DT)
        assert paper.u_safe[3] == tau_ref


def test_conflicting_sectors_give_up_the_least_critical_first():
    """A slot too low for the motion brought into it: the rows that are given up are never
    more critical (smaller h) than one that is kept, and the most critical row holds."""
    obstacles = ObstacleSet.from_points(window(0.6, 0.6))
    filt = SafetyFilter(CBF6, FP)
    conflicts = 0
    for vz in np.linspace(-1.5, 1.5, 7):
        for thrust in np.linspace(0.6, 1.4, 5) * M_G:
            state = replace(hovering(-2.6, vz), thrust_n=float(thrust))
            values = sector_cbfs(*state_args(state), obstacles, CBF6)
            result = filt.step(state, np.zeros(4), obstacles, DT)
            dropped = {r.split(":")[1] for r in result.relaxed if r.startswith(COLLISION + ":")}
            if not dropped:
                continue
            conflicts += 1
            kept = [
                v for k, v in enumerate(values) if v.n_obstacles and SECTOR_NAMES[k] not in dropped
            ]
            assert kept
            assert COLLISION not in result.relaxed
            lost = [values[SECTOR_NAMES.index(name)] for name in dropped]
            assert min(v.h for v in lost) >= max(v.h for v in kept)
            worst = min(kept, key=lambda v: v.h)
            assert float(worst.Lg_h @ result.u_safe) >= -worst.Lf_h - FP.alpha1 * worst.h - 1e-6
    assert conflicts > 0


@settings(max_examples=150, deadline=None)
@given(state=states(), offsets=near_obstacle_offsets(max_n=60), u_ref=u_input)
def test_with_nothing_given_up_the_answer_is_the_exact_optimum_over_all_rows(state, offsets, u_ref):
    obstacles = ObstacleSet.from_points(state.position_ned + offsets)
    result = SafetyFilter(CBF6, FP).step(state, u_ref, obstacles, DT)
    assert np.isfinite(result.u_safe).all()
    if result.relaxed:
        return
    A, lo, hi = rows_of_sectors(state, obstacles, FP)
    assert np.all(A @ result.u_safe >= lo - 1e-6 * (1.0 + np.abs(lo)))
    exact = solve_exact(np.array(FP.weights), u_ref, A, lo, hi)
    assert exact is not None
    scale = 1.0 + np.abs(exact).max()
    assert np.abs(result.u_safe - exact).max() <= 1e-5 * scale


def test_one_sector_filter_is_unchanged():
    """sectors=1 is the paper's single row (the row layout the other tests pin down)."""
    state = hovering(-2.6, vz_m_s=-0.3)
    obstacles = ObstacleSet.from_points(window(0.9, 0.5))
    one = SafetyFilter(replace(CBF6, sectors=1), FP).step(
        state, np.array([0.0, 0.0, 0.0, 100.0]), obstacles, DT
    )
    whole = composite_cbf(*state_args(state), obstacles, CBF6)
    assert one.h1 == pytest.approx(whole.h)
    np.testing.assert_allclose(one.Lg_h1, whole.Lg_h, rtol=1e-9, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_empty_sectors_never_constrain(seed):
    rng = np.random.default_rng(seed)
    state = hovering(-1.3)
    points = state.position_ned + np.array([3.0, 0.0, 0.0]) + rng.uniform(-0.3, 0.3, (20, 3))
    result = SafetyFilter(CBF6, FP).step(state, np.zeros(4), ObstacleSet.from_points(points), DT)
    assert result.n_obstacles == 20
    assert result.relaxed == ()


FP_AUTHORITY = replace(FP, max_rate_rad_s=8.0)


def low_room() -> np.ndarray:
    """Floor, a ceiling 2.1 m up and walls 1.2 m from the centre, 0.2 m apart."""
    side, height = np.arange(-1.2, 1.21, 0.2), np.arange(-2.1, 0.01, 0.2)
    s, d = (m.ravel() for m in np.meshgrid(side, height))
    walls = [np.column_stack((np.full(s.size, w), s, d)) for w in (1.2, -1.2)]
    walls += [np.column_stack((s, np.full(s.size, w), d)) for w in (1.2, -1.2)]
    return np.vstack((plane(0.0, 1.2), plane(-2.1, 1.2), *walls))


def test_conflicting_rows_are_met_within_the_rate_authority_or_given_up():
    """Just after a hand-over in a low room (the hover throttle still learnt, 1.96 m/s^2 of
    margin), floor, ceiling and walls cannot all be met: without the authority the QP met
    them at up to ~110 rad/s (25 rad/s since a solve stops at 1000 iterations, not 4000);
    with it every answer stays within 8 rad/s, the rows given up being the least critical."""
    obstacles = ObstacleSet.from_points(low_room())
    rng = np.random.default_rng(0)
    worst_free, checked = 0.0, 0
    for _ in range(400):
        x = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.7, -0.4)])
        v = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-1.0, 0.2)])
        R = rotation_from_euler_frd(*rng.uniform(-0.1, 0.1, 2), 0.0)
        state = VehicleState(x, v, R, float(rng.uniform(0.7, 1.3) * M_G))
        free = SafetyFilter(CBF6, FP).step(state, np.zeros(4), obstacles, DT, 1.96)
        worst_free = max(worst_free, float(np.abs(free.u_safe[:2]).max()))
        limited = SafetyFilter(CBF6, FP_AUTHORITY).step(state, np.zeros(4), obstacles, DT, 1.96)
        if "rate_authority" not in limited.relaxed:
            checked += 1
            assert np.abs(limited.u_safe[:2]).max() <= 8.0 + 1e-6
    assert worst_free > 2 * 8.0
    assert checked > 350


def test_the_rate_authority_never_limits_what_the_reference_asks():
    state = hovering(-1.3)
    far = ObstacleSet.from_points(np.array([[8.0, 0.0, -1.3]]))
    u_ref = np.array([20.0, -15.0, 3.0, 10.0])
    result = SafetyFilter(CBF6, FP_AUTHORITY).step(state, u_ref, far, DT)
    np.testing.assert_array_equal(result.u_safe, u_ref)
    assert result.relaxed == ()


def test_in_a_low_room_a_solve_stopped_at_the_cap_still_keeps_the_nearest_surface():
    """Floor and ceiling rows are nearly opposite in tau, met together only through the small
    roll and pitch terms: a thin set on which ADMM converges slowly (a step captured in a
    generated room with the SITL margin needed 185,000 iterations). A solve stopped at
    ``max_qp_iterations`` (1000, the default) is repaired, or the least critical row given
    up, and the nearest surface's row is kept and met."""
    obstacles = ObstacleSet.from_points(low_room())
    cbf = replace(CBF6, delta_v=0.3)
    fp = FP_AUTHORITY
    assert fp.max_qp_iterations == 1000  # the default; at 4000 none of these is stopped
    rng = np.random.default_rng(3)
    capped = 0
    for _ in range(300):
        x = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(-1.4, -0.6)])
        v = rng.normal(0.0, 0.3, 3)
        R = rotation_from_euler_frd(*rng.normal(0.0, 0.15, 2), rng.uniform(-3.0, 3.0))
        T = float(rng.uniform(0.7, 1.3) * M_G)
        u_ref = np.array([*rng.normal(0.0, 0.5, 3), rng.normal(0.0, 20.0)])
        result = SafetyFilter(cbf, fp).step(VehicleState(x, v, R, T), u_ref, obstacles, DT)
        capped += result.qp_iterations >= fp.max_qp_iterations
        values = sector_cbfs(x, v, R, T, obstacles, cbf)
        nearest = SECTOR_NAMES[int(np.argmin([value.h for value in values]))]
        assert COLLISION not in result.relaxed
        assert f"{COLLISION}:{nearest}" not in result.relaxed
        assert result.max_violation <= fp.constraint_tolerance
        assert np.isfinite(result.u_safe).all()
    assert capped > 0  # the path under test was taken
