"""The composite CBF's values against independent references, for any kappa and N."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp, softmax

from companion.core.cbf import CBFWorkspace, composite_cbf, nu_chain
from companion.core.frames import rotation_from_euler_frd
from companion.core.model import VehicleState
from companion.core.obstacles import ObstacleSet, ObstacleShapeError
from companion.core.params import CBFParams
from companion.safety import CBFParams as PublicCBFParams
from companion.safety import composite_cbf as public_composite_cbf

from .strategies import obstacle_arrays, state_args, states


def reference(state, points, params, disturbance=None):
    """h1, Lf h1, Lg h1 from the per-obstacle chain with scipy's log-sum-exp and softmax."""
    c = nu_chain(*state_args(state), points, params, disturbance_ned_m_s2=disturbance)
    s = np.tanh(c.nu2 / params.gamma)
    h = -(params.gamma / params.kappa) * logsumexp(-params.kappa * s)
    w = softmax(-params.kappa * s) / np.cosh(np.minimum(np.abs(c.nu2 / params.gamma), 350)) ** 2
    return h, float(w @ c.Lf_nu2), w @ c.Lg_nu2, c


def evaluate(state, points, params, workspace=None, disturbance=None):
    return composite_cbf(*state_args(state), points, params, workspace, disturbance)


@settings(max_examples=120, deadline=None)
@given(
    state=states(),
    points=obstacle_arrays(max_n=300),
    kappa=st.sampled_from([0.5, 20.0, 100.0, 1000.0]),
)
def test_matches_scipy_reference(state, points, kappa):
    params = CBFParams(kappa=kappa)
    value = evaluate(state, points, params)
    h, lf, lg, chain = reference(state, points, params)
    assert value.h == pytest.approx(h, rel=1e-12, abs=1e-11)
    scale = abs(lf) + 1e-300
    assert abs(value.Lf_h - lf) <= 1e-9 * max(scale, 1e-6 * np.abs(chain.Lf_nu2).max())
    lg_scale = max(np.abs(lg).max(), 1e-6 * np.abs(chain.Lg_nu2).max())
    assert np.abs(value.Lg_h - lg).max() <= 1e-9 * lg_scale
    assert value.nu0_min == pytest.approx(chain.nu0.min(), rel=1e-10, abs=1e-9)
    assert value.nu1_min == pytest.approx(chain.nu1.min(), rel=1e-10, abs=1e-8)
    assert value.nu2_min == pytest.approx(chain.nu2.min(), rel=1e-10, abs=1e-8)
    assert value.Lg_h[2] == 0.0


@pytest.mark.parametrize("n", [1, 10, 400, 10_000, 100_000])
@pytest.mark.parametrize("kappa", [1.0, 20.0, 1000.0])
def test_exact_and_finite_for_large_sets_and_sharp_softmin(n, kappa):
    rng = np.random.default_rng(n)
    params = CBFParams(kappa=kappa)
    st_ = VehicleState(np.array([0.5, -0.2, -1.3]), np.array([1.0, 0.3, -0.2]), np.eye(3), 24.0)
    points = rng.uniform(-30, 30, size=(n, 3))
    value = evaluate(st_, points, params, CBFWorkspace())
    h, lf, lg, _ = reference(st_, points, params)
    assert math.isfinite(value.h)
    assert math.isfinite(value.Lf_h)
    assert np.isfinite(value.Lg_h).all()
    assert value.h == pytest.approx(h, rel=1e-12, abs=1e-10)
    assert value.Lf_h == pytest.approx(lf, rel=1e-8, abs=1e-12)
    np.testing.assert_allclose(value.Lg_h, lg, rtol=1e-8, atol=1e-12)


def test_unshifted_formula_would_underflow_but_ours_does_not():
    """kappa = 1000 with 65,536 far points: sum exp(-kappa s) underflows to 0 unshifted."""
    params = CBFParams(kappa=1000.0)
    rng = np.random.default_rng(7)
    points = rng.uniform(20, 40, size=(65_536, 3))
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), 25.0)
    chain = nu_chain(
        state.position_ned, state.velocity_ned, state.R_body_to_ned, 25.0, points, params
    )
    with np.errstate(under="ignore", divide="ignore"):
        naive = np.exp(-params.kappa * np.tanh(chain.nu2 / params.gamma)).sum()
    assert naive == 0.0
    value = evaluate(state, points, params)
    expected = params.gamma * (1.0 - math.log(65_536) / params.kappa)
    assert value.h == pytest.approx(expected, rel=1e-12)


def test_workspace_reuse_gives_identical_results_across_sizes():
    ws = CBFWorkspace()
    rng = np.random.default_rng(3)
    state = VehicleState(np.zeros(3), np.array([1.0, 0, 0]), np.eye(3), 25.0)
    for n in (5, 400, 5, 1000):
        points = rng.uniform(-5, 5, size=(n, 3))
        a = evaluate(state, points, CBFParams(), ws)
        b = evaluate(state, points, CBFParams())
        assert (a.h, a.Lf_h) == (b.h, b.Lf_h)
        np.testing.assert_array_equal(a.Lg_h, b.Lg_h)


def test_virtual_obstacle_reproduces_lg_h():
    """(17): Lg h1 = (2W/m)(x - x_hat)^T R [T [e3]x, -e3] with x_hat the weighted mean."""
    rng = np.random.default_rng(11)
    R = rotation_from_euler_frd(0.2, -0.3, 1.0)
    state = VehicleState(np.array([1.0, 2.0, -1.5]), np.array([0.5, -0.5, 0.1]), R, 22.0)
    points = state.position_ned + rng.uniform(-2, 2, size=(50, 3))
    value = evaluate(state, points, CBFParams())
    d = state.position_ned - value.virtual_obstacle_ned
    r = (2.0 * value.weight_sum / 2.58) * (R.T @ d)
    expected = np.array([22.0 * r[1], -22.0 * r[0], 0.0, -r[2]])
    np.testing.assert_allclose(value.Lg_h, expected, rtol=1e-10)


def test_empty_set_and_non_finite_rows():
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), 25.0)
    empty = evaluate(state, np.empty((0, 3)), CBFParams())
    assert empty.h == math.inf
    assert empty.Lf_h == 0.0
    assert not empty.Lg_h.any()
    assert empty.virtual_obstacle_ned is None
    points = np.array([[2.0, 0, 0], [np.nan, 0, 0], [0, np.inf, 0], [0, 3.0, 0]])
    value = evaluate(state, points, CBFParams())
    clean = evaluate(state, points[[0, 3]], CBFParams())
    assert value.dropped_non_finite == 2
    assert value.n_obstacles == 2
    assert value.h == clean.h
    everything_bad = evaluate(state, np.full((3, 3), np.nan), CBFParams())
    assert everything_bad.h == math.inf
    assert everything_bad.dropped_non_finite == 3


@pytest.mark.parametrize(
    "bad", [np.zeros((4, 2)), np.zeros(3), [["a", "b", "c"]], np.zeros((2, 3, 1))]
)
def test_malformed_obstacles_are_refused(bad):
    with pytest.raises(ObstacleShapeError):
        ObstacleSet.from_points(bad)


def test_obstacle_set_is_immutable():
    obs = ObstacleSet.from_points(np.ones((3, 3)))
    with pytest.raises(ValueError, match="read-only"):
        obs.points_ned[0, 0] = 5.0


def test_public_entry_point_signature():
    params = PublicCBFParams(2.58, 9.81, 0.5, -3.0, -2.0, 40.0, 20.0)
    value = public_composite_cbf(
        np.zeros(3), np.zeros(3), np.eye(3), 25.3, np.array([[2.0, 0.0, 0.0]]), params
    )
    assert isinstance(value.h, float)
    assert isinstance(value.Lf_h, float)
    assert value.Lg_h.shape == (4,)
    # A point 2 m ahead: only a pitch-up (positive pitch rate) moves the vehicle away at first.
    assert value.Lg_h[1] > 0.0
    assert value.Lg_h[0] == pytest.approx(0.0, abs=1e-12)


def test_public_entry_point_accepts_plain_sequences():
    a = public_composite_cbf(
        [0.0, 0.0, -1.0], (1.0, 0.0, 0.0), np.eye(3).tolist(), 25, [[2, 0, -1]], PublicCBFParams()
    )
    b = public_composite_cbf(
        np.array([0.0, 0.0, -1.0]),
        np.array([1.0, 0, 0]),
        np.eye(3),
        25.0,
        np.array([[2.0, 0, -1]]),
        PublicCBFParams(),
    )
    assert (a.h, a.Lf_h) == (b.h, b.Lf_h)
    np.testing.assert_array_equal(a.Lg_h, b.Lg_h)


@settings(max_examples=120, deadline=None)
@given(
    state=states(),
    points=obstacle_arrays(max_n=300),
    delta_v=st.sampled_from([0.0, 0.05, 0.3, 2.0]),
    delta_a=st.sampled_from([0.0, 0.1, 0.5, 3.0]),
)
def test_matches_the_reference_with_approaching_obstacles(state, points, delta_v, delta_a):
    """The margins' terms (relative velocity and acceleration per obstacle) against the
    reference, which writes v - delta_v n_i and a - delta_a n_i out as vectors."""
    params = CBFParams(delta_v=delta_v, delta_a=delta_a)
    value = evaluate(state, points, params)
    h, lf, lg, chain = reference(state, points, params)
    assert value.h == pytest.approx(h, rel=1e-12, abs=1e-11)
    assert abs(value.Lf_h - lf) <= 1e-9 * max(abs(lf), 1e-6 * np.abs(chain.Lf_nu2).max())
    assert np.abs(value.Lg_h - lg).max() <= 1e-9 * max(
        np.abs(lg).max(), 1e-6 * np.abs(chain.Lg_nu2).max()
    )
    assert value.nu0_min == pytest.approx(chain.nu0.min(), rel=1e-10, abs=1e-9)
    assert value.nu1_min == pytest.approx(chain.nu1.min(), rel=1e-10, abs=1e-8)
    assert value.nu2_min == pytest.approx(chain.nu2.min(), rel=1e-10, abs=1e-8)


@settings(max_examples=80, deadline=None)
@given(
    state=states(),
    points=obstacle_arrays(max_n=200),
    disturbance=st.tuples(*[st.floats(-3, 3)] * 2).map(lambda d: np.array([*d, 0.0])),
    delta_a=st.sampled_from([0.0, 0.5]),
)
def test_a_known_disturbance_is_part_of_the_models_acceleration(
    state, points, disturbance, delta_a
):
    """a = g e3 - (T/m) R e3 + d in every term of the chain (core/cbf.py, "A known
    disturbance"), against the reference written with that a."""
    params = CBFParams(delta_a=delta_a)
    value = evaluate(state, points, params, disturbance=disturbance)
    h, lf, lg, chain = reference(state, points, params, disturbance)
    assert value.h == pytest.approx(h, rel=1e-12, abs=1e-11)
    assert abs(value.Lf_h - lf) <= 1e-9 * max(abs(lf), 1e-6 * np.abs(chain.Lf_nu2).max())
    assert np.abs(value.Lg_h - lg).max() <= 1e-9 * max(
        np.abs(lg).max(), 1e-6 * np.abs(chain.Lg_nu2).max()
    )


def test_a_wind_towards_a_wall_lowers_h1():
    """Held level against a wind blowing towards a wall 0.9 m ahead: without the wind the
    chain reads the tilt that cancels it as acceleration away from the wall."""
    params = CBFParams()
    wall = np.column_stack((np.full(25, 0.9), np.repeat(np.linspace(-1, 1, 5), 5),
                            np.tile(np.linspace(-2.3, -0.3, 5), 5)))  # fmt: skip
    tilt = 0.25  # rad, pitched back against 2.5 m/s^2 of wind towards +north
    R = np.array([[math.cos(tilt), 0, math.sin(tilt)], [0, 1, 0],
                  [-math.sin(tilt), 0, math.cos(tilt)]])  # fmt: skip
    x, v, T = np.array([0.0, 0.0, -1.3]), np.zeros(3), params.mass * params.g / math.cos(tilt)
    calm = composite_cbf(x, v, R, T, wall, params)
    windy = composite_cbf(x, v, R, T, wall, params, None, np.array([2.5 * 0.98, 0, 0]))
    assert windy.h < calm.h - 1.0


@pytest.mark.parametrize("delta_v", [0.1, 0.3, 1.0])
def test_at_rest_nu1_keeps_the_distance_a_surface_approaching_at_delta_v_needs(delta_v):
    """nu1 >= 0 at rest: |d|^2 - eps^2 >= 2 delta_v |d| / (-p0) (0.61 m at 0.3 m/s)."""
    params = CBFParams(delta_v=delta_v)
    k = 2.0 * delta_v / -params.p0
    boundary = (k + math.sqrt(k * k + 4.0 * params.eps**2)) / 2.0
    hover = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), params.mass * params.g)
    for distance, sign in ((boundary - 1e-3, -1.0), (boundary + 1e-3, 1.0)):
        value = evaluate(hover, np.array([[distance, 0.0, 0.0]]), params)
        assert math.copysign(1.0, value.nu1_min) == sign
    assert boundary > params.eps
    if delta_v == 0.3:
        assert boundary == pytest.approx(0.61, abs=0.005)
