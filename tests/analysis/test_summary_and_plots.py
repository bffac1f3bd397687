from __future__ import annotations

import math

import numpy as np
import pytest

from companion.analysis.plots import plot_log
from companion.analysis.summary import estimate_velocity_error, summarize_log


def _tick(t: float, state: str = "flying", h1: float = 1.0, deviation: float = 0.0) -> dict:
    return {
        "t_s": t,
        "state": state,
        "position_ned_m": [t, 0.0, -1.3],
        "velocity_ned_m_s": [0.8, 0.0, 0.0],
        "command_velocity_ned_m_s": [1.0, 0.0, 0.0],
        "u_ref": [0.0, 0.0, 0.0, 0.0],
        "u_safe": [deviation, 0.0, 0.0, 0.0],
        "h1": h1,
        "h2": 10.0,
        "nu0_min": 2.0 - t,
        "nu1_min": 3.0,
        "nu2_min": 4.0,
        "compute_us": 100.0,
        "relaxed": [],
    }


def test_summary_numbers() -> None:
    control = [_tick(0.0, state="engaging", h1=-5.0)]
    control += [_tick(0.01 * i, h1=None if i == 1 else 1.0 - 0.01 * i) for i in range(1, 101)]
    control[50]["u_safe"] = [0.5, 0.0, 0.0, 0.0]
    s = summarize_log(control)
    assert s["ticks"] == 100  # the engaging tick is not flight
    assert s["min_h1"] == pytest.approx(0.0)  # None (an empty set's inf) is skipped
    assert s["min_nu0"] == pytest.approx(1.0)
    assert s["intervention_share"] == pytest.approx(0.01)
    assert s["intervention_norm"]["max"] == pytest.approx(0.5)
    assert s["velocity_error_m_s"]["mean"] == pytest.approx(0.2)
    assert summarize_log(control, since_s=0.5)["ticks"] == 51
    assert math.isclose(summarize_log([])["intervention_share"], 0.0)


def test_plots_from_a_log(tmp_path) -> None:
    log = {
        "/control": [_tick(0.01 * i, deviation=0.01 * i) for i in range(200)],
        "/obstacles": [{"t_s": 0.0, "points_ned_m": [[1.0, 1.0, -1.3], [2.0, -1.0, -1.2]]}],
    }
    paths = plot_log(log, tmp_path, "test")
    assert [p.name for p in paths] == ["path.png", "constraints.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 10_000


def test_a_log_without_flight_is_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="nothing to plot"):
        plot_log({"/control": [_tick(0.0, state="connecting")]}, tmp_path)


def test_speed_share_is_the_velocity_along_the_command_over_the_commanded_speed() -> None:
    from companion.analysis.summary import speed_share

    def tick(v, c):
        return {"state": "flying", "t_s": 0.0, "velocity_ned_m_s": v,
                "command_velocity_ned_m_s": c}  # fmt: skip

    ticks = [
        tick([1.0, 0.0, 0.0], [2.0, 0.0, 0.0]),  # half as fast as asked
        tick([0.0, 3.0, 0.0], [2.0, 0.0, 0.0]),  # sideways: nothing along the command
        tick([5.0, 0.0, 0.0], [0.0, 0.0, 0.05]),  # a command under 0.1 m/s is not counted
        tick([5.0, 0.0, 0.0], None),  # nor no command
    ]
    assert speed_share(ticks) == 0.25
    assert speed_share(ticks[2:]) is None


def test_the_estimates_velocity_error_is_measured_against_the_truth_at_each_tick():
    """A truth at 25 Hz and ticks at 100 Hz on the same clock: the estimate 0.3 m/s east of a
    truth that accelerates north, then a 1 m/s spike on one tick."""
    truth_t = np.arange(0.0, 2.0, 0.04)
    truth = np.zeros((truth_t.size, 8))
    truth[:, 0] = truth_t
    truth[:, 4] = 0.5 * truth_t  # v_north = 0.5 t
    ticks = [{"t_s": t, "velocity_ned_m_s": [0.5 * t, 0.3, 0.0]} for t in np.arange(0.0, 1.9, 0.01)]
    ticks[100]["velocity_ned_m_s"][2] = 1.0
    ticks.append({"t_s": 5.0, "velocity_ned_m_s": [9.0, 9.0, 9.0]})  # after the truth: unused
    e = estimate_velocity_error(ticks, truth)
    assert e["p99"] == pytest.approx(0.3, abs=1e-6)
    assert e["horizontal_p99"] == pytest.approx(0.3, abs=1e-6)
    assert e["max"] == pytest.approx(np.hypot(0.3, 1.0), abs=1e-6)
    assert e["rms"] == pytest.approx(np.sqrt(0.09 + 1.0 / 190), abs=1e-6)
    assert estimate_velocity_error([], truth)["rms"] is None
