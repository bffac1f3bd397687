"""The standby setpoint (core/standby.py): safe to fly whoever flies it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.core.standby import StandbyParams, standby_setpoint

LEVEL = np.eye(3)


def _tilted(roll_rad: float, pitch_rad: float) -> np.ndarray:
    cr, sr, cp, sp = (
        math.cos(roll_rad),
        math.sin(roll_rad),
        math.cos(pitch_rad),
        math.sin(pitch_rad),
    )
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return Ry @ Rx


def test_level_and_still_is_a_hover() -> None:
    rates, throttle = standby_setpoint(np.zeros(3), LEVEL, 0.45)
    assert rates == pytest.approx(np.zeros(3))
    assert throttle == pytest.approx(0.45)


def test_it_pitches_back_against_a_northward_speed_and_levels_a_tilt() -> None:
    rates, _ = standby_setpoint(np.array([1.0, 0.0, 0.0]), LEVEL, 0.45)
    assert rates[1] > 0.1  # FRD pitch up: nose up, thrust backwards
    assert abs(rates[0]) < 1e-9
    assert rates[2] == 0.0
    rates, _ = standby_setpoint(np.zeros(3), _tilted(0.3, 0.0), 0.45)
    assert rates[0] < -0.5  # rolled right: roll back left


def test_falling_it_asks_more_throttle_and_never_beyond_its_band() -> None:
    _, falling = standby_setpoint(np.array([0.0, 0.0, 3.0]), LEVEL, 0.45)
    _, climbing = standby_setpoint(np.array([0.0, 0.0, -3.0]), LEVEL, 0.45)
    assert falling > 0.45 > climbing
    p = StandbyParams()
    for v in ([0, 0, 50.0], [0, 0, -50.0], [30.0, -30.0, 5.0]):
        for R in (LEVEL, _tilted(1.2, -0.8), _tilted(-2.5, 0.3)):
            rates, throttle = standby_setpoint(np.array(v), R, 0.45)
            assert np.abs(rates).max() <= p.rate_max_rad_s + 1e-9
            assert (
                0.45 * (1 - p.throttle_band) - 1e-9
                <= throttle
                <= 0.45 * (1 + p.throttle_band) + 1e-9
            )


def test_the_tilt_asked_is_bounded() -> None:
    # at 10 m/s the braking acceleration is clipped and the tilt kept at 15 degrees: from a
    # level start the rates ask about 4 x 15 degrees, no more
    rates, _ = standby_setpoint(np.array([10.0, 10.0, 0.0]), LEVEL, 0.45)
    assert np.hypot(rates[0], rates[1]) == pytest.approx(4.0 * math.sin(math.radians(15)), rel=0.05)
