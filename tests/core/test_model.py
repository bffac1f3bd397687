"""Model (9): the integrator against f + g u, SO(3) preserved, state validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from companion.core.model import (
    InvalidStateError,
    VehicleState,
    from_vector,
    propagate,
    state_derivative,
    to_vector,
)
from companion.core.params import CBFParams

from .strategies import states, u_input

P = CBFParams()


@settings(max_examples=100, deadline=None)
@given(state=states(), u=u_input)
def test_propagate_follows_f_plus_g_u(state, u):
    dt = 1e-6
    plus = to_vector(propagate(state, u, dt, P.mass, P.g))
    minus = to_vector(propagate(state, u, -dt, P.mass, P.g))
    numeric = (plus - minus) / (2 * dt)
    analytic = state_derivative(to_vector(state), u, P.mass, P.g)
    np.testing.assert_allclose(numeric, analytic, rtol=1e-6, atol=1e-6)


def test_attitude_stays_on_so3_over_a_long_integration():
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), 20.0)
    u = np.array([0.7, -1.3, 2.1, 0.5])
    for _ in range(20000):
        state = propagate(state, u, 0.001, P.mass, P.g)
    R = state.R_body_to_ned
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-10)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-10)


def test_free_fall_and_hover():
    hover = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), P.mass * P.g)
    after = propagate(hover, np.zeros(4), 1.0, P.mass, P.g)
    np.testing.assert_allclose(after.position_ned, 0.0, atol=1e-12)
    falling = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), 0.0)
    after = propagate(falling, np.zeros(4), 1.0, P.mass, P.g)
    assert after.position_ned[2] == pytest.approx(0.5 * P.g)  # NED: down is +z


def test_vector_round_trip():
    state = VehicleState(np.arange(3.0), np.arange(3.0) + 3, np.eye(3), 7.0)
    back = from_vector(to_vector(state))
    np.testing.assert_array_equal(back.R_body_to_ned, state.R_body_to_ned)
    assert back.thrust_n == 7.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position_ned": [np.nan, 0, 0]}, "non-finite"),
        ({"velocity_ned": [0, 0]}, "3 entries"),
        ({"R_body_to_ned": np.eye(2)}, "3x3"),
        ({"R_body_to_ned": np.diag([1.0, 1.0, 1.1])}, "not a rotation"),
        ({"thrust_n": float("inf")}, "thrust"),
        ({"velocity_ned": [5e3, 0, 0]}, "velocity"),
        ({"position_ned": "abc"}, "numeric"),
    ],
)
def test_create_refuses_bad_states(kwargs, match):
    fields = {
        "position_ned": np.zeros(3),
        "velocity_ned": np.zeros(3),
        "R_body_to_ned": np.eye(3),
        "thrust_n": 20.0,
    }
    fields.update(kwargs)
    with pytest.raises(InvalidStateError, match=match):
        VehicleState.create(**fields)
