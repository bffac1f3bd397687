"""The composite CBF against finite differences along the true dynamics of model (9)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

from companion.core.cbf import composite_cbf, nu_chain
from companion.core.model import VehicleState, propagate
from companion.core.params import CBFParams

from .strategies import near_obstacle_offsets, obstacle_arrays, state_args, states, u_input

PARAMS = CBFParams()


def time_derivative(fn, state: VehicleState, u: np.ndarray, params: CBFParams, dt: float = 1e-5):
    """d/dt fn(state(t)) at t=0 along (9) with u held, by Richardson-extrapolated central
    differences (truncation error O(dt^4), far below the 1e-6 asked)."""

    def central(h: float):
        plus = fn(propagate(state, u, h, params.mass, params.g))
        minus = fn(propagate(state, u, -h, params.mass, params.g))
        return (plus - minus) / (2.0 * h)

    return (4.0 * central(dt / 2.0) - central(dt)) / 3.0


def h1_of(obstacles: np.ndarray, params: CBFParams):
    def fn(s: VehicleState) -> float:
        return composite_cbf(*state_args(s), obstacles, params).h

    return fn


FD_STEP = 1e-5


def roundoff_floor(value: float, dt: float = FD_STEP) -> float:
    """What a central difference of a float64 function of size |value| can resolve."""
    return 64.0 * np.finfo(float).eps * max(abs(value), 1.0) / dt


def assert_derivative(numeric: float, analytic: float, scale: float, floor: float) -> None:
    """|numeric - analytic| below 1e-6 of the derivative's magnitude (or the roundoff floor)."""
    tolerance = 1e-6 * max(abs(analytic), scale) + floor
    assert abs(numeric - analytic) <= tolerance, (numeric, analytic, scale, floor)


@settings(max_examples=150, deadline=None)
@given(state=states(), u=u_input, obstacles=obstacle_arrays())
def test_h1_derivative_matches_lie_derivatives(state, u, obstacles):
    check_h1_derivative(state, u, obstacles, PARAMS)


def check_h1_derivative(state, u, points, params, dt=FD_STEP):
    """dh1/dt by finite differences against Lf h1 + Lg h1 u; returns (value, scale, floor)."""
    value = composite_cbf(
        *state_args(state),
        points,
        params,
    )
    numeric = time_derivative(h1_of(points, params), state, u, params, dt)
    analytic = value.Lf_h + float(value.Lg_h @ u)
    scale = abs(value.Lf_h) + float(np.abs(value.Lg_h * u).sum())
    floor = roundoff_floor(value.h, dt)
    assert_derivative(numeric, analytic, scale, floor)
    assert value.Lg_h[2] == 0.0
    return value, scale, floor


@settings(max_examples=150, deadline=None)
@given(state=states(), u=u_input, obstacles=near_obstacle_offsets())
def test_h1_derivative_near_obstacles_is_resolved(state, u, obstacles):
    """Obstacles 0.6-3 m away keep nu2 out of tanh saturation, so the check is never vacuous."""
    _, scale, floor = check_h1_derivative(state, u, state.position_ned + obstacles, PARAMS)
    assert floor < 1e-4 * scale


@settings(max_examples=60, deadline=None)
@given(
    state=states(),
    u=u_input,
    obstacles=obstacle_arrays(max_n=50),
    kappa=st.sampled_from([1.0, 20.0, 200.0, 1000.0]),
    gamma=st.sampled_from([5.0, 40.0, 400.0]),
)
def test_h1_derivative_for_other_kappa_and_gamma(state, u, obstacles, kappa, gamma):
    check_h1_derivative(state, u, obstacles, CBFParams(kappa=kappa, gamma=gamma), dt=2e-6)


@settings(max_examples=100, deadline=None)
@given(state=states(), u=u_input, obstacles=obstacle_arrays(max_n=20))
def test_each_nu_follows_its_chain_definition(state, u, obstacles):
    """(14): nu0' = nu1 + p0 nu0, nu1' = nu2 + p1 nu1 (drift only), nu2' = Lf nu2 + Lg nu2 u."""
    p = PARAMS
    chain = nu_chain(*state_args(state), obstacles, p)

    def nu(index: int):
        def fn(s: VehicleState) -> np.ndarray:
            c = nu_chain(*state_args(s), obstacles, p)
            return (c.nu0, c.nu1, c.nu2)[index]

        return fn

    expected = (
        chain.nu1 + p.p0 * chain.nu0,
        chain.nu2 + p.p1 * chain.nu1,
        chain.Lf_nu2 + chain.Lg_nu2 @ u,
    )
    scales = (
        np.abs(chain.nu1) + np.abs(p.p0 * chain.nu0),
        np.abs(chain.nu2) + np.abs(p.p1 * chain.nu1),
        np.abs(chain.Lf_nu2) + np.abs(chain.Lg_nu2 * u).sum(axis=1),
    )
    for j in range(3):
        numeric = time_derivative(nu(j), state, u, p)
        value = nu(j)(state)
        floor = 64.0 * np.finfo(float).eps * np.maximum(np.abs(value), 1.0) / FD_STEP
        tolerance = 1e-6 * np.maximum(np.abs(expected[j]), scales[j]) + floor
        assert np.all(np.abs(numeric - expected[j]) <= tolerance), f"nu{j}"
    assert np.all(chain.Lg_nu2[:, 2] == 0.0)


def _moving(points, directions, delta_v, delta_a, t):
    """Obstacles approaching along fixed directions: x_i + delta_v n_i t + delta_a n_i t^2 / 2."""
    return points + directions * (delta_v * t + 0.5 * delta_a * t * t)


@settings(max_examples=80, deadline=None)
@given(
    state=states(),
    u=u_input,
    offsets=near_obstacle_offsets(max_n=30),
    delta_v=st.sampled_from([0.1, 0.5, 2.0]),
    delta_a=st.sampled_from([0.0, 0.4, 3.0]),
)
def test_the_margins_chain_is_the_chain_of_obstacles_that_approach(
    state, u, offsets, delta_v, delta_a
):
    """With margins, (14) holds along the relative motion: each obstacle moving towards the
    vehicle along its direction at t = 0 at delta_v, accelerating at delta_a; and h1's Lie
    derivatives (the fast path) match the finite difference of that motion."""
    p = CBFParams(delta_v=delta_v, delta_a=delta_a)
    points = state.position_ned + offsets
    d0 = state.position_ned - points
    n0 = d0 / np.linalg.norm(d0, axis=1, keepdims=True)

    def chain_at(t: float):
        # At t the obstacles' velocity towards the vehicle is delta_v + delta_a t.
        s = propagate(state, u, t, p.mass, p.g)
        p_t = replace(p, delta_v=delta_v + delta_a * t)
        return nu_chain(*state_args(s), _moving(points, n0, delta_v, delta_a, t), p_t, n0)

    def h1_at(t: float) -> float:
        c = chain_at(t)
        return float(-(p.gamma / p.kappa) * logsumexp(-p.kappa * np.tanh(c.nu2 / p.gamma)))

    def derivative(fn):
        central = lambda h: (fn(h) - fn(-h)) / (2.0 * h)  # noqa: E731
        return (4.0 * central(FD_STEP / 2.0) - central(FD_STEP)) / 3.0

    chain = chain_at(0.0)
    expected = (
        chain.nu1 + p.p0 * chain.nu0,
        chain.nu2 + p.p1 * chain.nu1,
        chain.Lf_nu2 + chain.Lg_nu2 @ u,
    )
    for j in range(3):
        numeric = derivative(lambda t, j=j: (chain_at(t).nu0, chain_at(t).nu1, chain_at(t).nu2)[j])
        value = (chain.nu0, chain.nu1, chain.nu2)[j]
        floor = 64.0 * np.finfo(float).eps * np.maximum(np.abs(value), 1.0) / FD_STEP
        tolerance = 1e-6 * np.maximum(np.abs(expected[j]), np.abs(value)) + floor + 1e-7
        assert np.all(np.abs(numeric - expected[j]) <= tolerance), f"nu{j}"
    value = composite_cbf(*state_args(state), points, p)
    analytic = value.Lf_h + float(value.Lg_h @ u)
    scale = abs(value.Lf_h) + float(np.abs(value.Lg_h * u).sum())
    assert_derivative(derivative(h1_at), analytic, scale, roundoff_floor(value.h))
