"""The composite CBF against finite differences along the true dynamics of model (9)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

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
