"""The shaped chain (core/cbf.py, "A shaped chain"): class-K functions with the paper's slope
at the boundary and steeper inside, against the per-obstacle reference and finite differences
along model (9), with and without the margins."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.cbf import class_k, composite_cbf, nu_chain, sector_cbfs, sector_labels
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams, ParameterError

from .strategies import near_obstacle_offsets, obstacle_arrays, state_args, states, u_input
from .test_cbf_derivatives import FD_STEP, check_h1_derivative, time_derivative
from .test_cbf_values import reference

KNEES = st.sampled_from([(0.5, None), (None, 2.0), (1.0, 3.0), (4.0, 0.7)])


def test_class_k_has_the_papers_slope_at_zero_and_is_steeper_inside() -> None:
    psi = np.array([-2.0, -0.1, 0.0, 1e-6, 0.5, 2.0])
    a, slope, curve = class_k(psi, 3.0, 1.0)
    assert a[2] == 0.0
    assert slope[2] == 3.0  # the paper's P_k where nu is 0
    assert np.all(np.abs(a) >= 3.0 * np.abs(psi))  # steeper away from it, both signs
    assert a[5] == pytest.approx(3.0 * 2.0 * 5.0)
    h = 1e-6
    numeric = (class_k(psi + h, 3.0, 1.0)[0] - class_k(psi - h, 3.0, 1.0)[0]) / (2 * h)
    assert np.allclose(numeric, slope, rtol=1e-6)
    numeric2 = (class_k(psi + h, 3.0, 1.0)[1] - class_k(psi - h, 3.0, 1.0)[1]) / (2 * h)
    assert np.allclose(numeric2, curve, rtol=1e-5, atol=1e-6)
    linear = class_k(psi, 3.0, None)
    assert np.array_equal(linear[0], 3.0 * psi)
    assert np.all(linear[2] == 0.0)
    with pytest.raises(ParameterError, match="knee0"):
        CBFParams(knee0=0.0)


@settings(max_examples=100, deadline=None)
@given(
    state=states(),
    points=obstacle_arrays(max_n=200),
    knees=KNEES,
    delta_v=st.sampled_from([0.0, 0.3]),
    delta_a=st.sampled_from([0.0, 0.5]),
)
def test_the_fast_path_matches_the_per_obstacle_reference(state, points, knees, delta_v, delta_a):
    params = CBFParams(kappa=100.0, knee0=knees[0], knee1=knees[1], delta_v=delta_v,
                       delta_a=delta_a)  # fmt: skip
    value = composite_cbf(*state_args(state), points, params)
    h, lf, lg, chain = reference(state, points, params)
    assert value.h == pytest.approx(h, rel=1e-12, abs=1e-11)
    assert abs(value.Lf_h - lf) <= 1e-9 * max(abs(lf), 1e-6 * np.abs(chain.Lf_nu2).max())
    assert np.abs(value.Lg_h - lg).max() <= 1e-9 * max(
        np.abs(lg).max(), 1e-6 * np.abs(chain.Lg_nu2).max()
    )
    assert value.nu1_min == pytest.approx(chain.nu1.min(), rel=1e-10, abs=1e-8)
    assert value.nu2_min == pytest.approx(chain.nu2.min(), rel=1e-10, abs=1e-8)


@settings(max_examples=100, deadline=None)
@given(state=states(), u=u_input, offsets=near_obstacle_offsets(max_n=30), knees=KNEES)
def test_each_psi_follows_its_chain_and_h1_its_lie_derivatives(state, u, offsets, knees):
    """psi1 = nu0' + a0(nu0), psi2 = psi1' + a1(psi1), psi2' = Lf + Lg u along (9); and the
    composite's Lie derivatives against the finite difference of h1."""
    p = CBFParams(knee0=knees[0], knee1=knees[1])
    points = state.position_ned + offsets
    chain = nu_chain(*state_args(state), points, p)

    def nu(index: int):
        return lambda s: (lambda c: (c.nu0, c.nu1, c.nu2)[index])(
            nu_chain(*state_args(s), points, p)
        )

    expected = (
        chain.nu1 - class_k(chain.nu0, -p.p0, p.knee0)[0],
        chain.nu2 - class_k(chain.nu1, -p.p1, p.knee1)[0],
        chain.Lf_nu2 + chain.Lg_nu2 @ u,
    )
    for j in range(3):
        numeric = time_derivative(nu(j), state, u, p)
        value = nu(j)(state)
        floor = 64.0 * np.finfo(float).eps * np.maximum(np.abs(value), 1.0) / FD_STEP
        tolerance = 1e-6 * np.maximum(np.abs(expected[j]), np.abs(value) + 1.0) + floor
        assert np.all(np.abs(numeric - expected[j]) <= tolerance), f"psi{j}"
    check_h1_derivative(state, u, points, p)


def test_without_knees_it_is_the_papers_chain() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform(-3, 3, (50, 3))
    x, v, R = np.array([0.1, 0.2, -0.3]), np.array([1.0, -0.5, 0.2]), np.eye(3)
    linear = composite_cbf(x, v, R, 24.0, points, CBFParams())
    huge = composite_cbf(x, v, R, 24.0, points, CBFParams(knee0=1e9, knee1=1e9))
    assert huge.h == pytest.approx(linear.h, rel=1e-9)
    assert huge.Lf_h == pytest.approx(linear.Lf_h, rel=1e-7)
    assert np.allclose(huge.Lg_h, linear.Lg_h, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(state=states(), points=obstacle_arrays(max_n=100), knees=KNEES)
def test_each_sector_row_is_the_shaped_composite_of_its_points(state, points, knees):
    params = CBFParams(kappa=100.0, knee0=knees[0], knee1=knees[1], sectors=6)
    obstacles = ObstacleSet.from_points(points)
    rows = sector_cbfs(*state_args(state), obstacles, params)
    labels = sector_labels(obstacles, state.position_ned)
    kept = points[np.all(np.isfinite(points), axis=1)]
    for k, row in enumerate(rows):
        mine = kept[labels == k]
        if len(mine) == 0:
            assert row.n_obstacles == 0
            continue
        alone = composite_cbf(*state_args(state), mine, replace(params, sectors=1))
        assert row.h == pytest.approx(alone.h, rel=1e-9, abs=1e-9)
        assert row.Lf_h == pytest.approx(alone.Lf_h, rel=1e-7, abs=1e-7)
        assert np.allclose(row.Lg_h, alone.Lg_h, rtol=1e-7, atol=1e-9)
