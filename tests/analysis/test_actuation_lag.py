"""The rate loop's dead time and lag, fitted from setpoints and measured rates."""

from __future__ import annotations

import numpy as np
import pytest

from companion.analysis.actuation_lag import GRID_S, first_order, fit_axis, recommend, report


def _vehicle(dead_time_s: float, lag_s: float, seconds: float = 20.0, seed: int = 0):
    """Setpoints held for 11.7 ms each (PX4's offboard stream), a rate loop with the given
    dead time and lag, gyro samples at 250 Hz with noise."""
    rng = np.random.default_rng(seed)
    sp_t = np.arange(0.0, seconds, 0.0117)
    sp = np.convolve(rng.normal(0, 1.0, sp_t.size), np.ones(8) / 8, mode="same")
    fine_t = np.arange(0.0, seconds, 0.0005)
    held = sp[np.clip(np.searchsorted(sp_t, fine_t - dead_time_s, side="right") - 1, 0, None)]
    held[fine_t < dead_time_s] = sp[0]
    body = first_order(held, lag_s, 0.0005)
    gyro_t = np.arange(0.0, seconds, 0.004)
    gyro = np.interp(gyro_t, fine_t, body) + rng.normal(0, 0.01, gyro_t.size)
    return sp_t, sp, gyro_t, gyro


@pytest.mark.parametrize(
    ("dead_time_s", "lag_s"), [(0.05, 0.04), (0.0, 0.02), (0.02, 0.08), (0.1, 0.01)]
)
def test_a_known_rate_loop_is_found(dead_time_s, lag_s):
    fit = fit_axis("roll", *_vehicle(dead_time_s, lag_s))
    # the setpoint is held up to a grid step longer than it is: a step of slack on each
    assert fit.dead_time_s == pytest.approx(dead_time_s, abs=2 * GRID_S)
    assert fit.lag_s == pytest.approx(lag_s, rel=0.3, abs=0.006)
    assert fit.actuation_lag_s == pytest.approx(dead_time_s + lag_s / 2, abs=0.012)
    assert fit.fit_rms_rad_s < 0.05


def test_roll_and_pitch_decide_and_a_still_axis_does_not():
    roll = fit_axis("roll", *_vehicle(0.05, 0.04))
    pitch = fit_axis("pitch", *_vehicle(0.03, 0.04, seed=1))
    sp_t, sp, gyro_t, gyro = _vehicle(0.05, 0.04, seed=2)
    still = fit_axis("yaw", sp_t, sp * 0.001, gyro_t, gyro * 0.001)
    assert not still.excited
    assert recommend([roll, pitch, still]) == pytest.approx(roll.actuation_lag_s)
    text, data = report([roll, pitch, still], "x.ulg")
    assert "recommended px4.actuation_lag_s" in text
    assert "too little motion" in text
    assert data["actuation_lag_s"] == pytest.approx(roll.actuation_lag_s)
    assert data["rate_lag_s"] == pytest.approx(roll.lag_s)
    assert "px4.rate_lag_s" in text
    quiet = fit_axis("roll", sp_t, sp * 0.001, gyro_t, gyro * 0.001)
    assert recommend([quiet]) is None


def test_too_short_a_log_is_refused():
    sp_t, sp, gyro_t, gyro = _vehicle(0.05, 0.04, seconds=1.5)
    with pytest.raises(ValueError, match="under 2 s"):
        fit_axis("roll", sp_t, sp, gyro_t, gyro)


def test_the_command_refuses_what_is_not_a_ulog(tmp_path, capsys):
    from companion.cli import main

    junk = tmp_path / "flight.ulg"
    junk.write_bytes(b"\x00not a ulog" * 100)
    assert main(["actuation-lag", str(junk)]) == 2
    assert "not a readable ULog" in capsys.readouterr().err
    assert main(["actuation-lag", str(tmp_path / "missing.ulg")]) == 2
