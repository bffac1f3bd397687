"""The geometric reference controller (10a)-(10c): equilibrium, exact derivatives, tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.controller import InvalidReferenceError, Reference, reference_control
from companion.core.frames import hat, rotation_from_euler_frd, yaw_of
from companion.core.model import VehicleState, propagate
from companion.core.params import CBFParams, ControllerGains

from .strategies import finite, states

P = CBFParams()
GAINS = ControllerGains()
HOVER_T = P.mass * P.g


def control(state, ref):
    return reference_control(state, ref, GAINS, P.mass, P.g)


def test_hover_at_the_reference_is_an_equilibrium():
    state = VehicleState(np.array([1.0, 2.0, -1.3]), np.zeros(3), np.eye(3), HOVER_T)
    out = control(state, Reference(position_ned=np.array([1.0, 2.0, -1.3]), yaw_rad=0.0))
    np.testing.assert_allclose(out.u_ref, 0.0, atol=1e-12)
    assert out.thrust_desired_n == pytest.approx(HOVER_T)


def test_directions_of_correction_in_ned_frd():
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), HOVER_T)
    # Asked to fly north: pitch nose down (negative pitch rate in FRD).
    assert control(state, Reference(velocity_ned=np.array([1.0, 0, 0]))).u_ref[1] < 0.0
    # Asked to fly east: roll right (positive roll rate).
    assert control(state, Reference(velocity_ned=np.array([0, 1.0, 0]))).u_ref[0] > 0.0
    # Asked to climb (negative down velocity): more thrust.
    assert control(state, Reference(velocity_ned=np.array([0, 0, -1.0]))).u_ref[3] > 0.0


def circle(t: float, yaw0: float, yaw_rate: float) -> Reference:
    """A 2 m circle at 1.5 rad/s with a climb: exact position..jerk at time t."""
    w, r = 1.5, 2.0
    c, s = math.cos(w * t), math.sin(w * t)
    return Reference(
        position_ned=np.array([r * c, r * s, -1.3 - 0.2 * t]),
        velocity_ned=np.array([-r * w * s, r * w * c, -0.2]),
        acceleration_ned=np.array([-r * w * w * c, -r * w * w * s, 0.0]),
        jerk_ned=np.array([r * w**3 * s, -r * w**3 * c, 0.0]),
        yaw_rad=yaw0 + yaw_rate * t,
        yaw_rate_rad_s=yaw_rate,
    )


@settings(max_examples=100, deadline=None)
@given(state=states(), yaw0=finite(-3, 3), yaw_rate=finite(-1, 1))
def test_desired_rates_are_exact_time_derivatives(state, yaw0, yaw_rate):
    """Omega_d and T_d' against central differences along (9) driven by u_ref itself."""
    out = control(state, circle(0.0, yaw0, yaw_rate))
    if abs(out.thrust_desired_n) < 1.0:
        return  # near free fall the thrust direction is undefined by design
    dt = 1e-6
    plus = control(propagate(state, out.u_ref, dt, P.mass, P.g), circle(dt, yaw0, yaw_rate))
    minus = control(propagate(state, out.u_ref, -dt, P.mass, P.g), circle(-dt, yaw0, yaw_rate))
    Rd_dot = (plus.R_desired - minus.R_desired) / (2 * dt)
    expected = out.R_desired @ hat(out.omega_desired_rad_s)
    scale = 1.0 + np.abs(expected).max()
    assert np.abs(Rd_dot - expected).max() <= 1e-5 * scale
    Td_dot = (plus.thrust_desired_n - minus.thrust_desired_n) / (2 * dt)
    assert Td_dot == pytest.approx(out.thrust_desired_rate_n_s, rel=1e-5, abs=1e-4)


def simulate(state, ref, seconds, dt=0.01):
    for _ in range(round(seconds / dt)):
        u = control(state, ref).u_ref
        for _ in range(5):
            state = propagate(state, u, dt / 5, P.mass, P.g)
    return state


@pytest.mark.parametrize("velocity", [[1.0, 0, 0], [0, -1.0, 0], [0.7, 0.7, -0.5]])
def test_tracks_velocity_steps(velocity):
    start = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), HOVER_T)
    end = simulate(start, Reference(velocity_ned=np.array(velocity)), 4.0)
    np.testing.assert_allclose(end.velocity_ned, velocity, atol=0.02)


def test_holds_position_and_yaw_from_an_offset_start():
    start = VehicleState(
        np.array([1.0, -1.0, -0.5]),
        np.array([0.5, 0, 0]),
        rotation_from_euler_frd(0.2, -0.1, 0.5),
        20.0,
    )
    target = np.array([0.0, 0.0, -1.3])
    end = simulate(start, Reference(position_ned=target, yaw_rad=1.0), 8.0)
    np.testing.assert_allclose(end.position_ned, target, atol=0.02)
    assert yaw_of(end.R_body_to_ned) == pytest.approx(1.0, abs=0.01)
    assert end.thrust_n == pytest.approx(HOVER_T, rel=0.01)


@pytest.mark.parametrize(
    "ref",
    [
        Reference(velocity_ned=np.array([np.nan, 0, 0])),
        Reference(position_ned=np.array([0.0, 0.0])),
        Reference(yaw_rad=math.inf),
    ],
)
def test_invalid_references_are_refused(ref):
    with pytest.raises(InvalidReferenceError):
        ref.validate()


@given(st.floats(-3.0, 3.0))
def test_absent_yaw_holds_the_current_heading(yaw):
    R = rotation_from_euler_frd(0.0, 0.0, yaw)
    state = VehicleState(np.zeros(3), np.zeros(3), R, HOVER_T)
    out = control(state, Reference(velocity_ned=np.zeros(3)))
    assert abs(out.u_ref[2]) < 1e-9


def test_untracked_position_axes_have_no_effect():
    state = VehicleState(np.array([0.3, -0.2, -1.3]), np.array([0.5, 0.1, 0.0]), np.eye(3), HOVER_T)
    near = Reference(
        position_ned=np.array([0.0, 0.0, -1.3]),
        velocity_ned=np.array([1.0, 0, 0]),
        yaw_rad=0.0,
        position_axes=(False, False, True),
    )
    far = Reference(
        position_ned=np.array([50.0, -40.0, -1.3]),
        velocity_ned=np.array([1.0, 0, 0]),
        yaw_rad=0.0,
        position_axes=(False, False, True),
    )
    np.testing.assert_array_equal(control(state, near).u_ref, control(state, far).u_ref)
    tracked = Reference(
        position_ned=np.array([50.0, -40.0, -1.3]), velocity_ned=np.array([1.0, 0, 0]), yaw_rad=0.0
    )
    assert np.abs(control(state, tracked).u_ref - control(state, far).u_ref).max() > 0.1


def test_a_known_disturbance_is_cancelled_by_the_thrust_vector():
    """With v' = g e3 - (T/m) R e3 + d, hovering needs the thrust vector to take out d: the
    force direction R e3 the law aims at is along g e3 + d (a drag pushing south tilts the
    thrust to accelerate north)."""
    from companion.config import parse_settings
    from companion.core.controller import Reference, reference_control
    from companion.core.model import VehicleState

    p = parse_settings({})
    m, g = p.cbf.mass, p.cbf.g
    d = np.array([-1.0, 0.5, 0.0])
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), m * g)
    out = reference_control(state, Reference(position_ned=np.zeros(3)), p.controller, m, g, d)
    b3 = out.R_desired[:, 2]
    wanted = np.array([0.0, 0.0, g]) + d
    np.testing.assert_allclose(b3, wanted / np.linalg.norm(wanted), atol=1e-12)
