"""The predictor through the actuation dead time: the state the next command acts on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.actuation_delay import CommandsInFlight
from companion.core.model import VehicleState, propagate
from companion.core.params import CBFParams
from companion.sim.vehicle import VehicleConfig, VehiclePhysics

from .strategies import states, u_input

P = CBFParams()


def _flying(config: VehicleConfig) -> tuple[VehiclePhysics, float]:
    """The mock's physics in the air at 5 m, moving, at its hover throttle."""
    physics = VehiclePhysics(config)
    physics.on_ground = False
    physics.position_ned = np.array([0.0, 0.0, -5.0])
    physics.velocity_ned = np.array([0.5, -0.3, 0.1])
    throttle = physics.config.hover_throttle
    physics.thrust_n = physics.thrust_of_throttle(throttle)
    return physics, throttle


def _step(physics: VehiclePhysics, rates, throttle, dt, n, t, states_at) -> float:
    """``n`` physics steps of ``dt`` at ``rates``; each state kept by its step index."""
    for _ in range(n):
        physics.step(dt, rates, throttle, True)
        t += dt
        states_at[round(t / dt)] = VehicleState(
            physics.position_ned.copy(), physics.velocity_ned.copy(), physics.R.copy(),
            physics.thrust_n,
        )  # fmt: skip
    return t


def test_no_lag_is_the_papers_model():
    c = CommandsInFlight(0.0)
    state = VehicleState(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.eye(3), 20.0)
    c.sent(np.array([1.0, 0.0, 0.0, 5.0]), 0.0)
    assert c.predict(state, 0.01, P.mass, P.g) is state


def test_nothing_in_flight_predicts_nothing():
    state = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), 20.0)
    assert CommandsInFlight(0.07).predict(state, 1.0, P.mass, P.g) is state


@pytest.mark.parametrize("lag_s", [-0.01, 0.6, float("nan")])
def test_lag_outside_its_range_is_refused(lag_s):
    with pytest.raises(ValueError, match="actuation lag"):
        CommandsInFlight(lag_s)


@settings(max_examples=60, deadline=None)
@given(state=states(), u=u_input, lag_s=st.floats(0.01, 0.12))
def test_a_held_command_predicts_model_9_over_the_lag(state, u, lag_s):
    c = CommandsInFlight(lag_s)
    for k in range(40):  # 10 ms ticks, all the same command, well over the lag
        c.sent(u, k * 0.01)
    predicted = c.predict(state, 0.4, P.mass, P.g)
    exact = propagate(state, u, lag_s, P.mass, P.g)
    np.testing.assert_allclose(predicted.R_body_to_ned, exact.R_body_to_ned, atol=1e-9)
    assert predicted.thrust_n == pytest.approx(exact.thrust_n, abs=1e-9)
    np.testing.assert_allclose(predicted.velocity_ned, exact.velocity_ned, atol=2e-3)
    np.testing.assert_allclose(predicted.position_ned, exact.position_ned, atol=2e-4)


def test_only_the_window_counts_and_the_oldest_command_in_part():
    lag_s = 0.025
    c = CommandsInFlight(lag_s)
    hover = VehicleState(np.zeros(3), np.zeros(3), np.eye(3), P.mass * P.g)
    c.sent(np.array([50.0, 0.0, 0.0, 0.0]), 0.00)  # over before the window opens
    c.sent(np.array([1.0, 0.0, 0.0, 0.0]), 0.01)  # 5 ms of it inside [0.015, 0.04)
    c.sent(np.array([0.0, 2.0, 0.0, 0.0]), 0.02)  # 10 ms
    c.sent(np.array([0.0, 0.0, 3.0, 0.0]), 0.03)  # 10 ms, until now
    R = c.predict(hover, 0.04, P.mass, P.g).R_body_to_ned
    expected = propagate(hover, np.array([1.0, 0, 0, 0]), 0.005, P.mass, P.g)
    expected = propagate(expected, np.array([0, 2.0, 0, 0]), 0.01, P.mass, P.g)
    expected = propagate(expected, np.array([0, 0, 3.0, 0]), 0.01, P.mass, P.g)
    np.testing.assert_allclose(R, expected.R_body_to_ned, atol=1e-12)


def test_predicts_a_vehicle_with_that_dead_time():
    """Against the mock's physics (independent of core): a vehicle whose rates follow the
    setpoints after a pure dead time is where the predictor says, one dead time later."""
    lag_s, dt = 0.05, 0.002
    physics, throttle = _flying(
        VehicleConfig(rate_time_constant_s=dt, rate_delay_s=lag_s, motor_time_constant_s=dt)
    )
    c = CommandsInFlight(lag_s)
    rng = np.random.default_rng(3)
    t, states_at = 0.0, {}
    for tick in range(30):  # 10 ms ticks of random body rates, thrust held
        rates = rng.normal(0.0, 1.0, 3)
        c.sent(np.array([*rates, 0.0]), t)
        t = _step(physics, rates, throttle, dt, 5, t, states_at)
        if tick == 19:
            now_s, now_state = t, states_at[round(t / dt)]
            predicted = c.predict(now_state, now_s, physics.config.mass_kg, 9.81)
    later = states_at[round((now_s + lag_s) / dt)]
    drag = physics.config.linear_drag_n_s_m / physics.config.mass_kg * 0.6 * lag_s  # not in (9)
    np.testing.assert_allclose(predicted.R_body_to_ned, later.R_body_to_ned, atol=5e-3)
    np.testing.assert_allclose(predicted.velocity_ned, later.velocity_ned, atol=drag + 5e-3)
    np.testing.assert_allclose(predicted.position_ned, later.position_ned, atol=1e-3)
    # ... and the state now is not: the prediction matters.
    assert np.abs(now_state.R_body_to_ned - later.R_body_to_ned).max() > 0.02


def test_the_disturbance_the_controller_cancels_is_predicted_too():
    c = CommandsInFlight(0.07)
    hover = VehicleState(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.eye(3), P.mass * P.g)
    for k in range(10):
        c.sent(np.zeros(4), k * 0.01)
    drag = np.array([-1.0, 0.0, 0.0])  # SIH's: 1 m/s^2 against 1 m/s
    predicted = c.predict(hover, 0.1, P.mass, P.g, drag)
    np.testing.assert_allclose(predicted.velocity_ned, [1.0 - 0.07, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(predicted.position_ned, [0.07 - 0.5 * 0.07**2, 0, 0], atol=1e-9)


def test_with_the_rate_lag_it_predicts_a_vehicle_with_a_dead_time_and_a_lag():
    """Against the mock's physics: rates that follow the setpoints after 0.05 s of dead time
    through a 0.04 s first-order lag (SIH's). From the body's rates now, the lagged prediction
    (rate_lag_s 0.04, L = 0.05 + 0.04 / 2) is where the vehicle is one L later, and closer
    than taking the rates as the commands of L ago."""
    dead_s, tau_s, dt = 0.05, 0.04, 0.001
    lag_s = dead_s + tau_s / 2
    physics, throttle = _flying(
        VehicleConfig(rate_time_constant_s=tau_s, rate_delay_s=dead_s, motor_time_constant_s=dt)
    )
    lagged, plain = CommandsInFlight(lag_s, tau_s), CommandsInFlight(lag_s)
    rng = np.random.default_rng(5)
    t, states_at = 0.0, {}
    rates = np.zeros(3)
    for tick in range(40):  # 10 ms ticks of alternating random body rates, thrust held
        if tick <= 20:  # after "now" (tick 20) the newest command is held, as predicted
            rates = rng.normal(0.0, 1.5, 3) * (-1) ** tick
        for c in (lagged, plain):
            c.sent(np.array([*rates, 0.0]), t)
        t = _step(physics, rates, throttle, dt, 10, t, states_at)
        if tick == 20:
            now_s, now_state = t, states_at[round(t / dt)]
            measured = physics.rates_frd.copy()
            mass = physics.config.mass_kg
            predicted = lagged.predict(now_state, now_s, mass, 9.81, None, measured)
            as_commands = plain.predict(now_state, now_s, mass, 9.81)
    later = states_at[round((now_s + lag_s) / dt)]

    def angle(R):
        return float(np.arccos(np.clip((np.trace(R.T @ later.R_body_to_ned) - 1) / 2, -1, 1)))

    assert angle(predicted.R_body_to_ned) < 2e-3
    assert angle(as_commands.R_body_to_ned) > 3.0 * angle(predicted.R_body_to_ned)
    drag = physics.config.linear_drag_n_s_m / physics.config.mass_kg * 0.6 * lag_s  # not in (9)
    np.testing.assert_allclose(predicted.velocity_ned, later.velocity_ned, atol=drag + 5e-3)
    np.testing.assert_allclose(predicted.position_ned, later.position_ned, atol=1e-3)


def test_a_vanishing_rate_lag_is_the_dead_time_model():
    state = VehicleState(np.zeros(3), np.array([1.0, 0.2, 0.0]), np.eye(3), 24.0)
    rng = np.random.default_rng(9)
    a, b = CommandsInFlight(0.07), CommandsInFlight(0.07, 1e-7)
    for k in range(20):
        u = rng.normal(0.0, 1.0, 4)
        a.sent(u, k * 0.01)
        b.sent(u, k * 0.01)
    pa, pb = a.predict(state, 0.2, P.mass, P.g), b.predict(state, 0.2, P.mass, P.g, None, None)
    np.testing.assert_allclose(pb.R_body_to_ned, pa.R_body_to_ned, atol=1e-5)
    np.testing.assert_allclose(pb.position_ned, pa.position_ned, atol=1e-6)


@pytest.mark.parametrize("rate_lag_s", [-0.01, 0.2])
def test_a_rate_lag_beyond_twice_the_actuation_lag_is_refused(rate_lag_s):
    with pytest.raises(ValueError, match="rate lag"):
        CommandsInFlight(0.07, rate_lag_s)
