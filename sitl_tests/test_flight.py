"""The flight tests that run against both autopilots: the mocked PX4 and PX4 SITL (SIH).

Same assertions on both, judged on the simulator's truth (the mock's physics; SIH's
HIL_STATE_QUATERNION). Where a judgement compares the truth with what the app was told
(odometry), the target's ``estimator_error_m`` (``estimator_height_error_m`` for heights) is
the allowance: PX4's EKF on SIH, in PX4's own Hold, was 0.1-0.5 m from the truth, its height
in flight on a busy machine up to about 0.7 m (docs/px4.md, "Flying PX4", "Known limits").
"""

from __future__ import annotations

import signal
import time

import numpy as np

from companion.analysis.actuation_lag import fit_axis, recommend
from companion.flightlog.log import read_log
from companion.flightlog.ulog import read_rate_loop

from .conftest import fly
from .harness import MockPx4Process, free_udp_port, wait_until


def sample(target, seconds: float, period: float = 0.05, app=None, ned=None) -> list[dict]:
    """The target's truth every ``period``; with ``ned``, a joystick-like command at 20 Hz."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if ned is not None:
            app.velocity(ned)
        out.append(target.status())
        time.sleep(period)
    return out


def test_auto_engage_waits_for_px4_then_hovers_at_the_altitude_asked(flying):
    app, target = flying
    log = app.log()
    # px4.simulation: true, and PX4 itself says so (AUTOPILOT_VERSION: USB ids 0, 0; SYS_HITL 0)
    assert "event=simulator_confirmed px4_reports='USB vendor 0x0000, product 0x0000" in log
    assert "wait_ready confirmed by PX4" in log  # it asked to arm only once PX4 was armable
    assert log.count("request start_offboard") <= 2  # no flood of requests
    time.sleep(3.0)
    samples, estimates = [], []
    end = time.monotonic() + 4.0
    while time.monotonic() < end:
        samples.append(target.status())
        status = app.status()
        estimates.append(status["takeoff_ground_z_ned"] - status["position_ned"][2])
        time.sleep(0.05)
    # By the autopilot's estimate, at the altitude asked on average over 4 s; each sample, and
    # the truth beside it, within what the estimator may be off. The mock's estimate is
    # consistent: 1.31-1.34 m. PX4's on SIH is not (its position and its velocity disagree by
    # up to 0.15 m/s vertically, and the hold flies both): on a loaded machine the app's own
    # altitude swung +-0.1-0.15 m about 4 s means of 1.23-1.48 m in 14 runs (docs/limits.md, "Known
    # limits"), so the mean is held to 0.2 m there.
    mean_tolerance_m = 0.1 if isinstance(target, MockPx4Process) else 0.2
    assert abs(np.mean(estimates) - 1.3) < mean_tolerance_m, estimates
    assert np.all(np.abs(np.array(estimates) - 1.3) < 0.15 + target.estimator_error_m), estimates
    altitudes = np.array([-s["position_ned"][2] for s in samples])
    assert np.all(np.abs(altitudes - 1.3) < 0.15 + target.estimator_height_error_m), altitudes
    assert all(s["mode"] == "OFFBOARD" for s in samples)
    assert app.status()["fault"] is None


def test_tracks_1_m_s_velocity_steps(autopilot, start_app, tmp_path):
    app = fly(autopilot, start_app, log_dir=tmp_path / "log")
    for ned in ([1.0, 0.0, 0.0], [0.0, -1.0, 0.0]):
        samples = sample(autopilot, 5.0, app=app, ned=ned)
        settled = np.array([s["velocity_ned"] for s in samples[-40:]])  # the last 2 s
        # The truth: PX4's EKF velocity on SIH is off it by 0.25-0.5 m/s rms (docs/px4.md).
        tolerance = 0.12 + autopilot.estimator_velocity_error_m_s
        np.testing.assert_allclose(settled.mean(axis=0), ned, atol=tolerance)
        altitudes = np.array([-s["position_ned"][2] for s in samples])
        assert np.all(np.abs(altitudes - 1.3) < 0.3 + autopilot.estimator_height_error_m)
    assert app.status()["state"] == "flying"
    app.stop()
    # What the app controls, its estimate: within 0.15 m/s rms of the command, 2 s after it
    # (PX4 SITL: 0.08-0.10 measured; the mock: 0.02).
    control = read_log(next((tmp_path / "log").glob("*.mcap")))["/control"]
    for ned in ([1.0, 0.0, 0.0], [0.0, -1.0, 0.0]):
        ticks = [m for m in control if m["command_velocity_ned_m_s"] == ned]
        assert ticks, f"no tick flew {ned}"
        since = ticks[0]["t_s"] + 2.0
        errors = [np.subtract(m["velocity_ned_m_s"], ned) for m in ticks if m["t_s"] > since]
        rms = float(np.sqrt(np.mean(np.sum(np.square(errors), axis=1))))
        assert rms <= 0.15, (ned, rms)
    if hasattr(autopilot, "ulogs"):  # PX4: its own log of the flight gives the rate loop's lag
        autopilot.stop()  # the ULog complete
        fits = [fit_axis(a, *arrays) for a, arrays in read_rate_loop(autopilot.ulogs()[-1]).items()]
        # SIH, identified before: 0.05 s dead time, 0.04 s lag; the default 0.07 is from it
        assert 0.05 <= recommend(fits) <= 0.09, fits


def test_stops_in_front_of_a_static_wall(autopilot, start_app, tmp_path):
    start = np.array(autopilot.status()["position_ned"])
    ys, zs = np.meshgrid(np.arange(-2.0, 2.01, 0.2), np.arange(-3.0, 0.01, 0.2))
    offset = np.array([start[0], start[1], 0.0])
    wall = np.column_stack((np.full(ys.size, 3.0), ys.ravel(), zs.ravel())) + offset
    overrides = {"obstacles": {"static_points_ned": wall.tolist()}}
    app = fly(autopilot, start_app, overrides, log_dir=tmp_path / "log")
    samples = sample(autopilot, 10.0, app=app, ned=[1.0, 0.0, 0.0])
    app.stop()
    control = read_log(next((tmp_path / "log").glob("*.mcap")))["/control"]
    flown = [m for m in control if m["state"] == "flying"]
    # The configured wall in every tick of the flight: PX4 resets its attitude as its heading
    # aligns on the ground (reset_counter counts it), and that once dropped the static
    # points, so the vehicle flew on through the wall (CI; docs/reliability.md, "Estimator resets").
    assert flown, "no flying tick logged"
    assert {m["n_obstacles"] for m in flown} == {len(wall)}
    # The wall is in PX4's frame, so the app keeps eps plus three of the EKF's reported
    # position sd from it (obstacle_source.py): PX4 says about 3 mm on external odometry
    # (0.2 m on SIH's GPS), the mock its noise (none).
    margin_m = min(m["eps_margin_m"] for m in flown)
    assert "event=estimate_margin_unknown" not in app.log()  # both send the EKF's variance
    mock = isinstance(autopilot, MockPx4Process)
    if not mock:
        low, high = (0.3, 1.0) if autopilot.profile == "gps" else (0.0, 0.1)
        assert low <= margin_m <= high, margin_m
    positions = np.array([s["position_ned"] for s in samples])
    distances = np.min(np.linalg.norm(positions[:, None, :] - wall[None, :, :], axis=2), axis=1)
    assert positions[:, 0].max() > start[0] + 1.0  # it did fly towards the wall
    assert positions[:, 0].max() < wall[0, 0], "through the wall"  # the points are 0.2 m apart
    # The truth keeps eps but for what the estimate is off beyond the margin: on SIH the EKF
    # was 0.4-0.5 m behind the truth at the wall (2-2.5 of its sd), and the truth 0.49-0.73 m
    # from the wall in six approaches (0.07-0.34 m, two through it, without the margin).
    allowance_m = autopilot.estimator_error_m if mock else 0.15
    assert distances.min() >= 0.5 - allowance_m, distances.min()
    speed = np.linalg.norm(samples[-1]["velocity_ned"][:2])
    assert speed < 0.3 + autopilot.estimator_velocity_error_m_s  # and stopped there
    # In its own view, over the whole approach (the flight log, not the status's last tick):
    # on the mock, never more than 1 cm inside eps (a row per sector brakes the vehicle to
    # eps itself). PX4's EKF on SIH is another matter: over 25 such approaches its heading was
    # 1-24 deg off the truth's (median 15; the app flies that heading, and a windless SIH then
    # showed up to 0.7 m/s^2 of disturbance towards the wall) and the own view's nearest was
    # 0.33-0.64 m without the margin (docs/px4.md, "Flying PX4"), so it is held to the estimator's
    # allowance in the app's own view as on the truth.
    own_m = nearest_in_own_view(control, wall, [1.0, 0.0, 0.0])
    allowance = 0.01 if mock else autopilot.estimator_error_m
    assert own_m >= 0.5 + margin_m - allowance, own_m


def nearest_in_own_view(control: list[dict], points_ned, command_ned) -> float:
    """The app's nearest approach to ``points_ned`` by its own estimate while it flew
    ``command_ned``."""
    ticks = [m["position_ned_m"] for m in control if m["command_velocity_ned_m_s"] == command_ned]
    assert ticks, f"no tick flew {command_ned}"
    offsets = np.array(ticks)[:, None, :] - np.asarray(points_ned)[None, :, :]
    return float(np.linalg.norm(offsets, axis=2).min())


def test_yields_on_kick_out_and_never_re_engages(flying):
    app, target = flying
    target.fault("kick_offboard")
    wait_until(lambda: app.status()["state"] == "yielded", 4, "the app to yield")
    time.sleep(3.0)
    assert target.status()["mode"] != "OFFBOARD"
    assert app.status()["state"] == "yielded"
    assert "request start_offboard attempt" not in app.log().split("new=yielded")[-1]


def test_hold_on_sigterm_and_exit_0(flying):
    app, target = flying
    app.signal(signal.SIGTERM)
    assert app.wait(10) == 0
    wait_until(lambda: target.status()["mode"] == "AUTO.LOITER", 3, "PX4 in Hold")
    assert "event=hold reason=shutdown" in app.log()
    altitudes = [-s["position_ned"][2] for s in sample(target, 2.0)]
    assert min(altitudes) > 0.5  # Hold keeps it in the air


def test_operator_engage_needs_an_explicit_request(autopilot, start_app):
    app = fly(autopilot, start_app)  # airborne (auto engage), then handed back to PX4
    app.stop()
    wait_until(lambda: autopilot.status()["mode"] == "AUTO.LOITER", 5, "PX4 in Hold")
    op = start_app({"px4": {"engage": "operator"}}, autopilot=autopilot)
    wait_until(lambda: op.status()["state"] == "streaming", 30, "streaming setpoints")
    time.sleep(2.0)
    assert autopilot.status()["mode"] != "OFFBOARD"  # nothing happens without the request
    assert op.request({"cmd": "engage"})["ok"]
    wait_until(lambda: op.status()["state"] == "flying", 6, "the app flying after engage")
    # The truth's mode comes from PX4's 1 Hz HEARTBEAT on another link: up to a second behind
    # what the app saw on its own.
    wait_until(lambda: autopilot.status()["mode"] == "OFFBOARD", 2.5, "PX4 reporting Offboard")


def test_pilot_mode_flies_only_on_the_pilots_switch(autopilot, start_app):
    app = fly(autopilot, start_app)
    app.stop()
    wait_until(lambda: autopilot.status()["mode"] == "AUTO.LOITER", 5, "PX4 in Hold")
    pilot = start_app({"px4": {"engage": "pilot"}}, autopilot=autopilot)
    wait_until(lambda: pilot.status()["state"] == "streaming", 30, "streaming setpoints")
    time.sleep(2.0)
    assert autopilot.status()["mode"] != "OFFBOARD"
    assert pilot.request({"cmd": "engage"})["ok"]  # an engage request does nothing here
    time.sleep(1.5)
    assert autopilot.status()["mode"] != "OFFBOARD"
    autopilot.fault("pilot_offboard")
    wait_until(lambda: pilot.status()["state"] == "flying", 4, "the app flying")


def test_autopilot_killed_is_a_fault_and_the_app_holds(flying):
    """The autopilot dies mid-flight (each test has its own)."""
    app, target = flying
    target.fault("kill")
    wait_until(lambda: app.status()["state"] == "holding", 5, "the app to hold")
    log = app.log()
    assert "odometry stale" in log or "link to PX4 lost" in log
    assert app.proc.poll() is None  # the app stays up, waiting


def test_flies_through_odometry_gaps_on_a_busy_machine(autopilot, start_app, busy_cpus):
    """Two processes spinning beside it, and (on the mock) stalls of the whole simulator as
    SIH's lockstep has on a busy machine: gaps are flown through on the prediction, counted,
    and none is a fault."""
    if isinstance(autopilot, MockPx4Process):
        autopilot.stop()
        (autopilot.log_path.parent / "stalling").mkdir()
        autopilot = MockPx4Process(
            autopilot.log_path.parent / "stalling", free_udp_port(),
            "--stall-every-s", "2.0", "--stall-s", "0.12",
        )  # fmt: skip
    try:
        app = fly(autopilot, start_app)
        samples = sample(autopilot, 12.0, app=app, ned=[0.5, 0.0, 0.0])
        status = app.status()
        assert status["state"] == "flying", status
        assert status["fault"] is None
        altitudes = np.array([-s["position_ned"][2] for s in samples])
        assert np.all(np.abs(altitudes - 1.3) < 0.3 + autopilot.estimator_height_error_m)
        if isinstance(autopilot, MockPx4Process):
            assert autopilot.status()["stalls"] >= 2
            assert status["odometry_gaps"] >= 2  # seen, counted, flown through
            assert "event=odometry_gap" in app.log()
    finally:
        if isinstance(autopilot, MockPx4Process):
            autopilot.stop()
