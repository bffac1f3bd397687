"""Drills only the mock can do (freeze its estimator, drop its link, refuse arming, a
heavier vehicle), against the real application over real MAVLink. The flights that run
against PX4 SITL too are in ``test_flight.py``."""

from __future__ import annotations

import time

import numpy as np
import pytest

from companion.config import Settings

from .conftest import fly
from .harness import MockPx4Process, free_udp_port, logged_jumps, wait_until


@pytest.fixture
def flying(mock_px4, start_app):
    return fly(mock_px4, start_app), mock_px4


def sample(mock, seconds: float, period: float = 0.05) -> list[dict]:
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out.append(mock.status())
        time.sleep(period)
    return out


def fly_velocity(app, mock, ned: list[float], seconds: float) -> list[dict]:
    """Send the command at 20 Hz like a joystick, sampling the vehicle meanwhile."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        app.velocity(ned)
        out.append(mock.status())
        time.sleep(0.05)
    return out


def test_hold_on_odometry_freeze(flying):
    app, mock = flying
    mock.fault("freeze_odometry")
    wait_until(lambda: mock.status()["mode"] == "AUTO.LOITER", 3, "PX4 in Hold")
    assert "odometry stale" in app.log()
    assert app.status()["state"] == "holding"


def test_hold_on_link_loss_and_no_re_engage_after(flying):
    app, mock = flying
    mock.fault("drop_link")
    # PX4 sees the setpoints stop (COM_OF_LOSS_T) and holds; the app sees odometry stop.
    wait_until(lambda: mock.status()["mode"] == "AUTO.LOITER", 4, "PX4 failsafe to Hold")
    wait_until(lambda: app.status()["state"] == "holding", 4, "the app to hold")
    mock.fault("drop_link", on=False)
    time.sleep(2.0)
    assert mock.status()["mode"] == "AUTO.LOITER"
    assert app.status()["state"] == "holding"


def test_stalled_loop_trips_the_watchdog(flying):
    app, mock = flying
    assert app.request({"cmd": "inject_stall", "seconds": 1.5})["ok"]
    wait_until(lambda: mock.status()["mode"] == "AUTO.LOITER", 3, "watchdog Hold")
    assert "reason=loop_stalled" in app.log()
    wait_until(lambda: app.status()["state"] == "holding", 5, "the app to hold after the stall")


def test_refuses_offboard_without_odometry(mock_px4, start_app):
    mock_px4.fault("freeze_odometry")
    app = start_app()
    time.sleep(6.0)
    status = mock_px4.status()
    assert status["mode"] != "OFFBOARD"
    assert not status["armed"]
    assert app.status()["state"] == "waiting_odometry"


def test_hovers_despite_model_mismatch_wind_and_sensor_noise(tmp_path, mavlink_port, start_app):
    """The mock's truth: 2.8 kg, hover throttle 0.42, 1 m/s wind with gusts, slow rate loop,
    noisy and delayed odometry. The app believes 2.58 kg and 0.5, and adapts."""
    mock = MockPx4Process(
        tmp_path,
        mavlink_port,
        "--mass-kg",
        "2.8",
        "--hover-throttle",
        "0.42",
        "--wind",
        "1.0",
        "0.0",
        "0.0",
        "--gust-std",
        "0.3",
        "--odometry-noise-m",
        "0.005",
        "--odometry-delay-s",
        "0.005",
        "--rate-time-constant-s",
        "0.05",
        "--motor-time-constant-s",
        "0.04",
    )
    try:
        app = start_app()
        wait_until(lambda: app.status()["state"] == "flying", 40, "the app to fly")
        time.sleep(6.0)
        samples = sample(mock, 3.0)
        altitudes = np.array([-s["position_ned"][2] for s in samples])
        assert np.all(np.abs(altitudes - 1.3) < 0.25), altitudes
        # Hovering takes throttle 0.42 whatever mass the app believes: that is what it learns.
        assert abs(app.status()["hover_throttle"] - 0.42) < 0.02
    finally:
        mock.stop()


def test_refused_arming_never_reaches_offboard(mock_px4, start_app):
    mock_px4.fault("refuse_arming")
    app = start_app({"px4": {"engage_timeout_s": 10.0}})
    # the first refusal, however long a busy machine takes to get there
    wait_until(lambda: "name=arm result=failed" in app.log(), 60, "a refused arm")
    assert not mock_px4.status()["armed"]
    assert mock_px4.status()["mode"] != "OFFBOARD"
    wait_until(lambda: "retrying in" in app.log(), 20, "a retry")
    log = app.log()
    assert "retrying in" in log  # retried with backoff, not once and forever
    wait_until(lambda: app.status()["state"] == "engage_failed", 20, "engage_failed")
    assert "arm" in app.status()["engage_failed"]


def test_exception_in_a_tick_holds(flying):
    app, mock = flying
    assert app.request({"cmd": "inject_exception"})["ok"]
    wait_until(lambda: mock.status()["mode"] == "AUTO.LOITER", 3, "Hold after the exception")
    assert "exception in tick" in app.log()
    assert app.status()["state"] == "holding"


def test_consecutive_overruns_hold(flying):
    app, mock = flying
    # 20 ms a tick: beyond the 15 ms (1.5 periods) an overrun is, whatever the tick's own
    # compute and its phase against PX4's 11.7 ms odometry (12 ms was 13-14.5 ms: flaky)
    limit = Settings().loop.max_consecutive_overruns
    # a burst shorter than the limit is flown through (a late tick still sends the filter's
    # answer; PX4's Hold knows no obstacles)...
    assert app.request({"cmd": "inject_slow_ticks", "seconds_per_tick": 0.02,
                        "ticks": limit // 2})["ok"]  # fmt: skip
    time.sleep(1.0)
    assert mock.status()["mode"] == "OFFBOARD"
    # ...the limit in a row is a fault and a Hold
    assert app.request({"cmd": "inject_slow_ticks", "seconds_per_tick": 0.02,
                        "ticks": limit + 3})["ok"]  # fmt: skip
    wait_until(lambda: mock.status()["mode"] == "AUTO.LOITER", 3, "Hold after overruns")
    assert f"loop overran {limit} ticks in a row" in app.log()


def test_app_restarted_mid_flight_does_not_take_over(flying, start_app):
    app, mock = flying
    app.proc.kill()  # the app dies; PX4 holds after COM_OF_LOSS_T
    app.proc.wait(5)
    wait_until(lambda: mock.status()["mode"] == "AUTO.LOITER", 4, "PX4 failsafe to Hold")
    again = start_app()
    wait_until(lambda: again.status()["state"] == "yielded", 30, "the restarted app to wait")
    time.sleep(2.0)
    assert mock.status()["mode"] == "AUTO.LOITER"


def test_a_config_that_says_simulator_refuses_to_fly_a_px4_that_reports_a_vehicle(
    tmp_path, mavlink_port, start_app
):
    """Issue 13, item 6: a loopback UDP URL (mavlink-router in front of a real PX4) and
    ``px4.simulation: true`` used to allow auto engage. The mock reports a Pixhawk 6X's USB
    ids in AUTOPILOT_VERSION, as a flight controller does: the app refuses to fly, exit 2."""
    mock = MockPx4Process(tmp_path, mavlink_port, "--usb-ids", "0x3185", "0x0035")
    try:
        app = start_app()  # engage: auto, px4.simulation: true, on the loopback
        wait_until(lambda: app.proc.poll() is not None, 60, "the app to refuse and exit")
        assert app.proc.returncode == 2
        log = app.log_path.read_text()
        assert "event=refusing_to_fly" in log
        assert "a flight controller (USB vendor 0x3185, product 0x0035)" in log
        assert not mock.status()["armed"]
    finally:
        mock.stop()


@pytest.mark.parametrize(
    "glitch",
    [
        # A position and a velocity beyond any multirotor's: the same refusal for any size
        # beyond the bounds (tests/app/test_estimate_check.py tries 5e5 m too).
        {"offset_m": [500.0, 0.0, 0.0]},
        {"velocity_m_s": [900.0, 0.0, 0.0]},
    ],
    ids=["500m", "900m_s"],
)
def test_a_glitching_estimate_is_not_flown_on(flying, glitch):
    """Issue 13, item 7: the estimate wrong for 1.5 s, unannounced. It flew the vehicle at
    full throttle to 0.15 m above the floor, 15 m away; now the samples are refused, the
    app flies its prediction for the gap limit and then holds, and says why."""
    app, mock = flying
    start = np.array(mock.status()["position_ned"])
    assert mock.request({"cmd": "fault", "name": "estimator_glitch", "seconds": 1.5, **glitch})[
        "ok"
    ]
    truth = [np.array(s["position_ned"]) for s in sample(mock, 3.0)]
    wait_until(lambda: app.status()["state"] == "holding", 3, "the app to hold")
    log = app.log()
    assert "event=odometry_rejected reason='odometry implausible" in log
    assert "event=fault reason='odometry implausible" in log
    heights = np.array([-p[2] for p in truth])
    horizontal = np.array([np.linalg.norm(p[:2] - start[:2]) for p in truth])
    assert heights.min() > 1.0, heights.min()  # it hovered at 1.3 m
    assert horizontal.max() < 0.5, horizontal.max()


def test_an_estimator_reset_is_followed_not_flown_back(flying):
    """The EKF moves its estimate 3 m and says so (reset_counter): the hold moves with the
    estimate, so the vehicle stays where it is instead of flying 3 m back to the old anchor."""
    app, mock = flying
    start = np.array(mock.status()["position_ned"])
    estimate_before = np.array(app.status()["position_ned"])
    assert mock.request({"cmd": "fault", "name": "estimator_reset", "jump_m": [3.0, -2.0, 0.0]})[
        "ok"
    ]
    truth = [np.array(s["position_ned"]) for s in sample(mock, 3.0)]
    horizontal = np.array([np.linalg.norm(p[:2] - start[:2]) for p in truth])
    assert horizontal.max() < 0.3, horizontal.max()
    status = app.status()
    assert status["state"] == "flying"
    assert status["fault"] is None
    moved = np.array(status["position_ned"]) - estimate_before
    np.testing.assert_allclose(moved[:2], [3.0, -2.0], atol=0.3)
    # The drill's, not only the heading alignment's on the ground (the mock's, as PX4's).
    jumps = logged_jumps(app.log(), "estimator_reset")
    assert any(np.allclose(jump, [3.0, -2.0, 0.0], atol=0.1) for jump in jumps), jumps


def test_the_heading_alignment_at_start_keeps_the_static_wall(tmp_path, start_app):
    """The mock's EKF converges 8 s after its start, with the app already listening: its
    heading aligns in an announced 1.5 deg reset, as PX4's does at every start. The static
    wall is kept through it (it was dropped once, and on PX4 SITL the vehicle then flew
    through it), and the vehicle stops in front of it."""
    mock = MockPx4Process(tmp_path, free_udp_port(), "--estimator-ready-s", "8")
    try:
        start = np.array(mock.status()["position_ned"])
        ys, zs = np.meshgrid(np.arange(-2.0, 2.01, 0.2), np.arange(-3.0, 0.01, 0.2))
        wall = np.column_stack((np.full(ys.size, 2.5), ys.ravel(), zs.ravel()))
        wall += [start[0], start[1], 0.0]
        app = fly(mock, start_app, {"obstacles": {"static_points_ned": wall.tolist()}})
        turns = [
            float(line.split("turn_deg=")[1].split()[0])
            for line in app.log().splitlines()
            if "event=estimator_reset" in line
        ]
        assert any(abs(turn - 1.5) < 0.2 for turn in turns), turns  # the app saw it
        assert app.status()["obstacles"] == len(wall)
        positions = []
        end = time.monotonic() + 6.0
        while time.monotonic() < end:
            app.velocity([1.0, 0.0, 0.0])
            positions.append(mock.status()["position_ned"])
            time.sleep(0.05)
        distances = np.linalg.norm(np.array(positions)[:, None, :] - wall[None], axis=2)
        assert distances.min() >= 0.5 - mock.estimator_error_m, distances.min()
        assert np.array(positions)[:, 0].max() > start[0] + 1.0  # it did fly at the wall
    finally:
        mock.stop()
