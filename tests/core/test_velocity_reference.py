from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.velocity_reference import (
    AT_REST_M_S,
    SmoothVelocity,
    VelocityCommand,
    VelocityReference,
)

DT = 0.01


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1, 1)), min_size=1, max_size=6
    ),
    st.floats(0.5, 5.0),
    st.floats(1.0, 20.0),
)
def test_acceleration_and_jerk_stay_within_their_limits(targets, max_accel, max_jerk) -> None:
    s = SmoothVelocity(max_accel, max_jerk)
    previous_a = np.zeros(3)
    for target in targets:  # steps, as a stick slammed from one side to the other
        for _ in range(80):
            _v, a = s.step(np.array(target), DT)
            assert np.linalg.norm(a) <= max_accel + 1e-9
            assert np.linalg.norm(a - previous_a) <= max_jerk * DT + 1e-9
            previous_a = a


def test_it_reaches_the_command_and_comes_back_to_rest() -> None:
    s = SmoothVelocity(2.0, 6.0)
    for _ in range(400):
        v, _a = s.step(np.array([1.0, 0.0, 0.0]), DT)
    assert v == pytest.approx([1.0, 0.0, 0.0], abs=0.01)
    for _ in range(400):
        v, _a = s.step(np.zeros(3), DT)
    assert np.linalg.norm(v) < 0.01


def test_a_lost_command_brakes_smoothly_then_holds_where_it_stopped() -> None:
    ref = VelocityReference(3.0, max_accel_m_s2=2.0, max_jerk_m_s3=6.0)
    x = np.array([0.0, 0.0, -1.3])
    ref.reset(x, 0.0, None)
    for _ in range(300):
        r = ref.update(x, VelocityCommand(np.array([1.5, 0.0, 0.0]), 0.0, 0.0), DT)
        x = x + r.velocity_ned * DT
    assert r.position_axes == (False, False, True)  # velocity flown, altitude held
    speeds = []
    for _ in range(300):
        r = ref.update(x, None, DT)  # the command is gone
        speeds.append(float(np.linalg.norm(r.velocity_ned)))
        x = x + r.velocity_ned * DT
    decel = -np.diff(speeds) / DT
    snap = int(np.argmax(np.array(speeds) == 0.0))  # where the hold takes over
    assert decel[: snap - 1].max() <= 2.0 + 1e-6  # no step to zero...
    assert speeds[snap - 1] <= AT_REST_M_S + 2.0 * DT  # ...but the last sliver of speed
    assert speeds[-1] == 0.0
    assert r.position_axes == (True, True, True)
    assert r.position_ned[:2] == pytest.approx(x[:2], abs=0.02)  # holds where it came to rest


def test_altitude_hold_moves_with_the_climb_command_within_its_lead() -> None:
    ref = VelocityReference(3.0, max_altitude_lead_m=1.0)
    x = np.array([0.0, 0.0, -1.3])
    ref.reset(x, 0.0, None)
    for _ in range(500):  # a climb command while the vehicle does not move (held back)
        r = ref.update(x, VelocityCommand(np.array([0.0, 0.0, -1.0]), 0.0, 0.0), DT)
    assert r.position_ned[2] == pytest.approx(-2.3)


def test_descent_is_limited_apart_from_climb_and_horizontal_speed() -> None:
    ref = VelocityReference(1.5, max_descent_m_s=1.0)
    ref.reset(np.zeros(3), 0.0, None)
    fast = VelocityCommand(np.array([3.0, 0.0, 3.0]), 0.0, 0.0)  # forward and down, too fast
    for _ in range(600):
        r = ref.update(np.zeros(3), fast, DT)
    assert r.velocity_ned == pytest.approx([1.5, 0.0, 1.0], abs=0.01)  # NED: +z is down
    ref.reset(np.zeros(3), 0.0, None)
    up = VelocityCommand(np.array([0.0, 0.0, -3.0]), 0.0, 0.0)
    for _ in range(600):
        r = ref.update(np.zeros(3), up, DT)
    assert r.velocity_ned[2] == pytest.approx(-1.5, abs=0.01)  # climbing: the speed limit


def test_a_hand_over_climbs_to_the_goal_altitude_at_the_climb_rate():
    ref = VelocityReference(1.5)
    ref.reset(np.array([0.0, 0.0, -0.45]), 0.0, goal_z_ned=-1.3)
    zs = []
    for _ in range(300):  # 3 s at 100 Hz
        r = ref.update(np.array([0.0, 0.0, -0.45]), None, 0.01)
        zs.append(r.position_ned[2])
    assert np.all(np.diff(zs) >= -0.5 * 0.01 - 1e-12)  # never faster than 0.5 m/s
    assert zs[-1] == pytest.approx(-1.3)
    assert not ref.climbing


def test_the_operators_own_climb_cancels_the_goal():
    ref = VelocityReference(1.5)
    ref.reset(np.array([0.0, 0.0, -0.45]), 0.0, goal_z_ned=-1.3)
    cmd = VelocityCommand(np.array([0.0, 0.0, 0.3]), 0.0, 0.0)  # descending
    ref.update(np.array([0.0, 0.0, -0.45]), cmd, 0.01)
    assert not ref.climbing


@pytest.mark.parametrize("yaw_rate", [50.0, 1e6, -1e6])
def test_every_sources_yaw_rate_is_limited_here(yaw_rate) -> None:
    """Issue 13, item 4: the operator channel's 1e6 rad/s reached PX4."""
    ref = VelocityReference(1.5, max_yaw_rate_rad_s=2.0)
    ref.reset(np.zeros(3), 0.0, None)
    r = ref.update(np.zeros(3), VelocityCommand(np.zeros(3), yaw_rate, 0.0), DT)
    assert r.yaw_rate_rad_s == pytest.approx(math.copysign(2.0, yaw_rate))
    assert abs(r.yaw_rad) <= 2.0 * DT + 1e-12


@pytest.mark.parametrize(
    ("velocity", "yaw_rate"),
    [([math.nan, 0.0, 0.0], 0.0), ([0.0, math.inf, 0.0], 0.0), ([1.0, 0.0, 0.0], math.nan)],
)
def test_a_command_that_is_not_finite_is_a_hover(velocity, yaw_rate) -> None:
    ref = VelocityReference(1.5)
    ref.reset(np.zeros(3), 0.0, None)
    r = ref.update(np.zeros(3), VelocityCommand(np.array(velocity), yaw_rate, 0.0), DT)
    assert np.isfinite(r.position_ned).all()
    assert r.yaw_rate_rad_s == 0.0
    assert r.velocity_ned == pytest.approx([0.0, 0.0, 0.0])
