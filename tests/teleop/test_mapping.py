from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.teleop.mapping import (
    AxisBinding,
    StickMapping,
    StickState,
    shape_axis,
    stick_command,
)

HELD = {"BTN_TR"}


def test_deadband_and_expo() -> None:
    assert shape_axis(0.05, 0.08, 0.0) == 0.0
    assert shape_axis(1.0, 0.08, 0.3) == pytest.approx(1.0)
    assert shape_axis(-1.0, 0.08, 0.3) == pytest.approx(-1.0)
    # halfway through the live travel: linear 0.5, with expo 0.3 less than that
    half = 0.08 + 0.92 * 0.5
    assert shape_axis(half, 0.08, 0.0) == pytest.approx(0.5)
    assert shape_axis(half, 0.08, 0.3) == pytest.approx(0.7 * 0.5 + 0.3 * 0.125)
    assert shape_axis(math.nan, 0.08, 0.3) == 0.0


@given(st.floats(-2, 2), st.floats(0, 0.5), st.floats(0, 1))
def test_shaping_is_monotonic_bounded_and_odd(x: float, deadband: float, expo: float) -> None:
    y = shape_axis(x, deadband, expo)
    assert -1.0 <= y <= 1.0
    assert shape_axis(-x, deadband, expo) == pytest.approx(-y)
    assert shape_axis(x + 0.01, deadband, expo) >= y - 1e-12


def test_mode_2_right_stick_flies_left_stick_climbs_and_yaws() -> None:
    m = StickMapping(deadband=0.0, expo=0.0)
    # evdev Y axes grow downwards: right stick pushed up is ABS_RY = -1
    c = stick_command(StickState({"ABS_RY": -1.0}, HELD), m)
    assert c.velocity_m_s == pytest.approx((m.max_horizontal_m_s, 0.0, 0.0))
    c = stick_command(StickState({"ABS_RX": 0.5}, HELD), m)
    assert c.velocity_m_s == pytest.approx((0.0, 0.5 * m.max_horizontal_m_s, 0.0))
    c = stick_command(StickState({"ABS_Y": -1.0}, HELD), m)  # left stick up: climb (NED -z)
    assert c.velocity_m_s == pytest.approx((0.0, 0.0, -m.max_climb_m_s))
    c = stick_command(StickState({"ABS_X": 1.0}, HELD), m)
    assert c.yaw_rate_rad_s == pytest.approx(m.max_yaw_rate_rad_s)
    assert c.frame == "heading"
    assert c.enable


def test_axes_and_signs_are_configurable() -> None:
    m = StickMapping(forward=AxisBinding("ABS_Z", 1.0), deadband=0.0, expo=0.0)
    c = stick_command(StickState({"ABS_Z": 0.5, "ABS_RY": -1.0}, HELD), m)
    assert c.velocity_m_s[0] == pytest.approx(0.5 * m.max_horizontal_m_s)


def test_a_diagonal_is_not_faster() -> None:
    m = StickMapping(deadband=0.0, expo=0.0)
    c = stick_command(StickState({"ABS_RY": -1.0, "ABS_RX": 1.0}, HELD), m)
    assert math.hypot(*c.velocity_m_s[:2]) == pytest.approx(m.max_horizontal_m_s)


def test_released_dead_man_is_a_hover() -> None:
    m = StickMapping()
    c = stick_command(StickState({"ABS_RY": -1.0, "ABS_X": 1.0}, set()), m)
    assert not c.enable
    assert c.velocity_m_s == (0.0, 0.0, 0.0)
    assert c.yaw_rate_rad_s == 0.0


def test_invalid_mapping_is_refused() -> None:
    with pytest.raises(ValueError, match="deadband"):
        StickMapping(deadband=1.0)
    with pytest.raises(ValueError, match="max_climb"):
        StickMapping(max_climb_m_s=0.0)
