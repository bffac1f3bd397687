"""Thrust at the PX4 boundary: T_est + tau dt, normalisation, saturation, adaptation."""

from __future__ import annotations

import pytest

from companion.core.thrust import ThrustInterface

M, G = 2.58, 9.81


def test_hover_thrust_maps_to_the_hover_throttle():
    t = ThrustInterface(M, G, 0.42)
    assert t.throttle_of(M * G) == (pytest.approx(0.42), False)
    assert t.throttle_of(2 * M * G)[0] == pytest.approx(0.84)


def test_saturation_is_reported_and_t_est_follows_what_was_deliverable():
    t = ThrustInterface(M, G, 0.6, estimate_time_constant_s=0.01)
    for _ in range(100):
        cmd = t.command(5000.0, 0.01)
    assert cmd.throttle == 1.0
    assert cmd.saturated
    assert t.thrust_estimate_n == pytest.approx(M * G / 0.6, rel=1e-6)
    cmd = t.command(-1e6, 0.01)
    assert cmd.throttle == 0.0


def test_command_with_a_one_tick_estimate_is_t_est_plus_tau_dt():
    t = ThrustInterface(M, G, 0.5, estimate_time_constant_s=0.01)
    t.reset(20.0)
    cmd = t.command(100.0, 0.01)
    assert cmd.thrust_n == pytest.approx(21.0)
    assert cmd.throttle == pytest.approx(0.5 * 21.0 / (M * G))


@pytest.mark.parametrize("time_constant_s", [0.01, 0.03, 0.05, 0.2])
def test_the_modelled_thrust_moves_at_the_commanded_rate(time_constant_s):
    """Model (9) has T' = tau: whatever the estimate's time constant, T_est must move by
    tau dt per tick (the command leads it), not a fraction of that."""
    t = ThrustInterface(M, G, 0.5, estimate_time_constant_s=time_constant_s)
    t.reset(20.0)
    for _ in range(50):
        t.command(40.0, 0.01)
    assert t.thrust_estimate_n == pytest.approx(20.0 + 40.0 * 0.5)


def test_adaptation_finds_the_true_hover_throttle():
    """The real vehicle hovers at 0.45 while the config says 0.5."""
    t = ThrustInterface(M, G, 0.5, adapt_time_constant_s=1.0)
    true_hover = 0.45
    for _ in range(2000):
        throttle = t.hover_throttle  # what the app sends to hover
        accel_down = G - G * throttle / true_hover  # what the vehicle then does
        t.adapt(throttle, accel_down, 1.0, 0.01)
    assert t.hover_throttle == pytest.approx(true_hover, abs=1e-3)


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.2])
def test_rejects_impossible_hover_throttle(bad):
    with pytest.raises(ValueError, match="hover_throttle"):
        ThrustInterface(M, G, bad)


@pytest.mark.parametrize("true_hover", [0.4, 0.6])
def test_right_after_the_hand_over_the_hover_throttle_is_learnt_fast_then_slowly(true_hover):
    """20% off at the hand-over: within 2% of the truth after 1 s (the slow 4 s adaptation
    alone was still 15% off), and the bound on the model's acceleration error covers the
    error that remains all along, then is 0 once the learning phase ends."""
    t = ThrustInterface(M, G, 0.5)
    t.reset()
    assert t.learning
    steps = 0
    while t.learning:
        throttle = t.hover_throttle
        accel_down = G - G * throttle / true_hover
        error_m_s2 = abs(accel_down)  # what model (9) does not know this tick
        assert t.acceleration_error_bound_m_s2(0.25) >= error_m_s2 - 1e-9
        t.adapt(throttle, accel_down, 1.0, 0.01)
        steps += 1
        if steps == 100:
            assert t.hover_throttle == pytest.approx(true_hover, rel=0.02)
    assert steps == 200  # learn_duration_s 2 s at 100 Hz
    assert t.acceleration_error_bound_m_s2(0.25) == 0.0
    before = t.hover_throttle
    t.adapt(before, G - G * before / (true_hover * 1.1), 1.0, 0.01)  # now the slow way
    assert abs(t.hover_throttle - before) < 0.01 * abs(true_hover * 1.1 - before) + 1e-6
    t.reset()  # the next hand-over learns again
    assert t.learning
    assert t.acceleration_error_bound_m_s2(0.2) == pytest.approx(0.2 * G)


def test_the_hover_px4_held_is_learnt_before_the_hand_over() -> None:
    """PX4 hovers a vehicle 40% heavier than believed on 0.7 of throttle (its ATTITUDE_TARGET
    thrust), MPC_THR_HOVER says 0.5: a second of PX4's hold teaches 0.7, and the learning
    after the hand-over still runs."""
    t = ThrustInterface(2.58, 9.81, hover_throttle=0.5)
    for _ in range(100):  # 1 s of PX4's Hold at 100 Hz: no vertical acceleration, level
        t.observe_px4(0.7, 0.0, 1.0, 0.01)
    assert t.hover_throttle == pytest.approx(0.7, abs=0.01)
    assert t.px4_observed_s == pytest.approx(1.0)
    t.reset()
    assert t.learning


def test_px4_samples_that_say_nothing_are_not_learnt() -> None:
    t = ThrustInterface(2.58, 9.81, hover_throttle=0.5)
    t.observe_px4(0.0, 0.0, 1.0, 0.01)  # idle (on the ground)
    t.observe_px4(0.6, 0.0, 0.5, 0.01)  # tilted 60 deg
    t.observe_px4(0.6, 9.0, 1.0, 0.01)  # falling
    assert t.hover_throttle == 0.5
    assert t.px4_observed_s == 0.0
