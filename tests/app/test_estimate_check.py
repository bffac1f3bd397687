"""Odometry that jumps, glitches or resets (issue 13, item 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.app.estimate_check import EstimateCheck
from companion.app.odometry_timing import OdometryTracker
from companion.edges.px4 import Odometry

DT = 0.01


def _hover(check: EstimateCheck, seconds: float, t0: float = 0.0, counter=0) -> float:
    t = t0
    for _ in range(round(seconds / DT)):
        t += DT
        assert check.check(t, np.array([0.0, 0.0, -1.3]), np.zeros(3), counter).kind == "ok"
    return t


@pytest.mark.parametrize(
    ("position", "velocity", "says"),
    [
        ([500.0, 0.0, -1.3], [0.0, 0.0, 0.0], "position jumped 500.00 m"),
        ([5e5, 0.0, -1.3], [0.0, 0.0, 0.0], "position jumped"),
        ([0.0, 0.0, -1.3], [900.0, 0.0, 0.0], "speed 900.0 m/s"),
        ([0.0, 0.0, -1.3], [0.0, 0.0, 8.0], "velocity jumped 8.00 m/s"),
        ([0.0, math.nan, -1.3], [0.0, 0.0, 0.0], "position not finite"),
        ([0.0, 0.0, -1.3], [math.inf, 0.0, 0.0], "speed inf"),
    ],
)
def test_a_glitch_is_implausible(position, velocity, says):
    check = EstimateCheck()
    t = _hover(check, 1.0)
    verdict = check.check(t + DT, np.array(position), np.array(velocity), 0)
    assert verdict.kind == "implausible"
    assert says in verdict.reason


def test_the_allowance_grows_with_the_time_since_the_last_plausible_sample():
    check = EstimateCheck()
    t = _hover(check, 1.0)
    moved = np.array([1.0, 0.0, -1.3])  # 1 m off, unannounced
    assert check.check(t + DT, moved, np.zeros(3), 0).kind == "implausible"
    # 0.2 s on, 0.5 + 15 x 0.04 = 1.1 m may have been flown: plausible again
    assert check.check(t + 0.2, moved, np.zeros(3), 0).kind == "ok"


def test_a_reset_the_estimator_announces_is_accepted_with_its_jump():
    check = EstimateCheck()
    t = _hover(check, 1.0)
    verdict = check.check(t + DT, np.array([3.0, -1.0, -1.3]), np.zeros(3), 1)
    assert verdict.kind == "reset"
    np.testing.assert_allclose(verdict.jump_ned, [3.0, -1.0, 0.0])
    assert check.check(t + 2 * DT, np.array([3.0, -1.0, -1.3]), np.zeros(3), 1).kind == "ok"


def _odometry(t: float, x: float, v: float = 0.0, counter=0) -> Odometry:
    return Odometry(
        t, round(t * 1e6), np.array([x, 0.0, -1.3]), np.array([v, 0.0, 0.0]), np.eye(3),
        np.zeros(3), counter,
    )  # fmt: skip


def test_the_tracker_flies_on_the_prediction_through_a_glitch_and_faults_if_it_lasts():
    tracker = OdometryTracker(0.3, 0.01, 2.58, 9.81)
    t = 0.0
    for _ in range(100):
        t += DT
        state = tracker.update(t, _odometry(t, 0.0), 25.3)
    assert state.usable
    glitch = []
    for _ in range(50):  # +500 m for 0.5 s
        t += DT
        glitch.append(tracker.update(t, _odometry(t, 500.0), 25.3))
    assert all(abs(s.position_ned[0]) < 0.1 for s in glitch)  # never flown on
    assert all(s.predicted and not s.new_sample for s in glitch)
    assert glitch[10].usable  # a glitch shorter than the gap limit is flown through
    assert not glitch[-1].usable  # a longer one is a fault
    assert glitch[-1].implausible.startswith("odometry implausible: position jumped")
    t += DT
    back = tracker.update(t, _odometry(t, 0.0), 25.3)
    assert back.usable
    assert back.implausible is None


def test_the_tracker_hands_a_reset_on():
    tracker = OdometryTracker(0.3, 0.01, 2.58, 9.81)
    t = 0.0
    for _ in range(100):
        t += DT
        tracker.update(t, _odometry(t, 0.0, counter=4), 25.3)
    t += DT
    state = tracker.update(t, _odometry(t, 3.0, counter=5), 25.3)
    assert state.usable
    assert state.new_sample
    np.testing.assert_allclose(state.reset_jump_ned, [3.0, 0.0, 0.0], atol=1e-9)
    assert state.position_ned[0] == pytest.approx(3.0)


def _turning(check: EstimateCheck, seconds: float, yaw_rate: float, t0: float = 0.0):
    """Hover while yawing at ``yaw_rate``; the samples carry the attitude and the rates."""
    from companion.core.frames import rotation_from_euler_frd

    t, yaw = t0, 0.0
    rates = np.array([0.0, 0.0, yaw_rate])
    for _ in range(round(seconds / DT)):
        t += DT
        yaw += yaw_rate * DT
        R = rotation_from_euler_frd(0.0, 0.0, yaw)
        assert check.check(t, np.array([0.0, 0.0, -1.3]), np.zeros(3), 0, R, rates).kind == "ok"
    return t, yaw, rates


@pytest.mark.parametrize(("heading_jump_deg", "moved"), [(0.0, True), (0.5, True), (5.0, False)])
def test_a_reset_says_how_far_it_turned_the_frame_beyond_the_rates(heading_jump_deg, moved):
    """PX4's reset_counter also counts heading resets: a reset whose attitude changed by
    what the yaw rate explains is a translation (the map can move with it); one whose
    heading jumped is a turn (the map cannot)."""
    from companion.app.estimate_check import MAX_TRANSLATION_ONLY_TURN_RAD
    from companion.core.frames import rotation_from_euler_frd

    check = EstimateCheck()
    t, yaw, rates = _turning(check, 1.0, yaw_rate=0.8)  # 0.8 rad/s: 0.46 deg a sample
    R = rotation_from_euler_frd(0.0, 0.0, yaw + 0.8 * DT + math.radians(heading_jump_deg))
    verdict = check.check(t + DT, np.array([1.0, 2.0, -1.3]), np.zeros(3), 1, R, rates)
    assert verdict.kind == "reset"
    np.testing.assert_allclose(verdict.jump_ned, [1.0, 2.0, 0.0])
    assert math.degrees(verdict.turn_rad) == pytest.approx(heading_jump_deg, abs=1e-6)
    assert (verdict.turn_rad <= MAX_TRANSLATION_ONLY_TURN_RAD) == moved


def test_a_reset_without_the_attitude_is_taken_as_a_translation():
    check = EstimateCheck()
    t = _hover(check, 1.0)
    verdict = check.check(t + DT, np.array([3.0, -1.0, -1.3]), np.zeros(3), 1)
    assert verdict.kind == "reset"
    assert verdict.turn_rad == 0.0
