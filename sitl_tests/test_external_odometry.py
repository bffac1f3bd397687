"""Flying on external odometry, as the paper's vehicle does (docs/px4.md, "Flying without GPS"):
the simulated LiDAR-inertial odometry published over Zenoh as nav_msgs/Odometry, the app
forwarding it to the EKF, against the mock's EKF (sim/vision_estimator.py) and PX4's EKF2 on
SIH with GPS and magnetometer off. Judged on the simulator's truth.

The targets of issue 30 on the app's hover are a std of 0.04 m per axis and a drift of 0.05 m
over 60 s; measured on PX4 0.013 / 0.017 / 0.009 m and 0.014 m (docs/px4.md, "Holding
position"). The test holds every axis to the target's 0.04 m and the horizontal drift to
0.05 m over 20 s, on a machine that may be busy.
"""

from __future__ import annotations

import os
import re
import time

import numpy as np
import pytest

from companion.sim.px4_profiles import EXTERNAL_ODOMETRY_PARAMS, read_params_file

from .conftest import MOCK_TWIN_SKIP, _fly_mock_twins, fly
from .harness import AppProcess, MockPx4Process, free_udp_port, wait_until


@pytest.fixture(params=["mock", "px4"])
def autopilot(request, tmp_path):
    """The mock's EKF or PX4's, each on the simulated odometry the app forwards."""
    if request.param == "mock":
        if getattr(request.node, "has_px4_twin", False) and not _fly_mock_twins():
            pytest.skip(MOCK_TWIN_SKIP)
        mock = MockPx4Process(tmp_path, free_udp_port(), external_odometry=True)
        yield mock
        mock.stop()
    else:
        yield request.getfixturevalue("px4_holder").get()


def truth_positions(target, seconds: float, period: float = 0.1) -> np.ndarray:
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out.append(target.status()["position_ned"])
        time.sleep(period)
    return np.array(out)


def test_hovers_on_the_forwarded_odometry(autopilot, start_app):
    app = fly(autopilot, start_app)
    log = app.log()
    assert "event=ekf_origin_set" in log
    assert "altitude=0" in log
    setup = "EKF2_EV_CTRL=15 EKF2_GPS_CTRL=0 EKF2_MAG_TYPE=5 EKF2_HGT_REF=3"
    assert f"event=estimator_setup external_odometry=True {setup}" in log, log[-3000:]
    time.sleep(4.0)  # the climb's end settled
    hover = truth_positions(autopilot, 20.0)
    std = hover.std(axis=0)
    drift = hover[-30:].mean(axis=0) - hover[:30].mean(axis=0)
    assert np.all(std < 0.04), (std, drift)
    assert np.linalg.norm(drift[:2]) < 0.05, (std, drift)  # horizontal
    altitude = -hover[:, 2].mean()
    assert abs(altitude - 1.3) < 0.15, altitude
    odometry = app.status()["external_odometry"]
    assert odometry["forwarded"] > 500, odometry
    assert not odometry["lost"], odometry
    assert odometry["refused"] == {}, odometry
    assert 25.0 < odometry["latency_ms_p50"] < 60.0, odometry  # the source's 30 ms, and Zenoh
    assert app.status()["state"] == "flying"


def test_a_dropout_and_a_relocalisation_in_flight_move_no_height(autopilot, start_app):
    app = fly(autopilot, start_app)
    time.sleep(2.0)
    before = truth_positions(autopilot, 2.0)
    assert autopilot.odometry.request({"cmd": "dropout", "s": 0.5})["ok"]
    during = truth_positions(autopilot, 4.0)
    assert app.status()["state"] == "flying"
    heights = -np.concatenate([before, during])[:, 2]
    assert np.ptp(heights) < 0.25, heights  # no reset by an origin's altitude (+489 m)
    assert abs(-during[-10:, 2].mean() - 1.3) < 0.15
    # A relocalisation of 0.3 m: passed on as a reset; PX4's estimate jumps with it and
    # the app follows the jump instead of flying the vehicle 0.3 m to undo it.
    assert autopilot.odometry.request({"cmd": "jump", "m": [0.3, 0.0, 0.0]})["ok"]
    after = truth_positions(autopilot, 4.0)
    log = app.log()
    assert "event=odometry_reset" in log, log[-2000:]
    jumps = [float(m) for m in re.findall(r"event=estimator_reset jump_ned_m=\[([-\d.]+),", log)]
    assert any(0.2 < j < 0.4 for j in jumps), jumps
    # Not flown back by the jump (that would be 0.3 m south); PX4 SITL's EKF2 carries a
    # transient through its reset: the vehicle drifted 0.16-0.18 m north (docs/px4.md).
    moved = after[-10:, :2].mean(axis=0) - during[-10:, :2].mean(axis=0)
    assert np.linalg.norm(moved) < 0.25, (moved, jumps)
    assert np.ptp(-after[:, 2]) < 0.25
    assert app.status()["state"] == "flying"


def test_refuses_to_engage_when_px4_waits_for_odometry_nobody_sends(autopilot, tmp_path):
    """PX4 set up for external odometry (no GPS), the app not configured to forward any."""
    app = AppProcess(tmp_path, autopilot.app_port, {"operator": {"allow_fault_injection": True}})
    try:
        wait_until(lambda: app.status()["engage_blocked"] is not None, 60, "the refusal")
        status = app.status()
        assert "nothing feeds it" in status["engage_blocked"], status
        time.sleep(3.0)
        assert app.status()["state"] == "streaming"
        assert not autopilot.status()["armed"]
        assert "event=engage_blocked" in app.log()
    finally:
        app.stop()


@pytest.mark.skipif(os.environ.get("COMPANION_SKIP_GPS_PROFILE") == "1", reason="asked")
def test_px4_sitl_gps_profile_still_flies(px4_holder, start_app):
    """The outdoor profile: SIH's GPS and magnetometer, no external odometry; its EKF is
    0.1-0.5 m off the truth (docs/px4.md, "Two profiles"), its margin 0.3 m/s."""
    px4 = px4_holder.get("gps")
    app = fly(px4, start_app, {"cbf": {"obstacle_speed_margin_m_s": px4.obstacle_speed_margin_m_s}})
    assert "event=estimator_setup external_odometry=False" in app.log()
    hover = truth_positions(px4, 8.0)
    assert abs(-hover[:, 2].mean() - 1.3) < 0.15 + px4.estimator_height_error_m
    assert app.status()["state"] == "flying"


def test_px4_holds_every_parameter_of_the_vehicle_file(px4_holder):
    """What config/px4/external_odometry.params asks is what PX4 holds once started: EKF2
    raises EKF2_DELAY_MAX to its largest sensor delay by itself (the airspeed's 100 ms by
    default), so a file asking 50 alone got 100 (docs/px4.md, "Holding position")."""
    px4 = px4_holder.get()
    asked = read_params_file(EXTERNAL_ODOMETRY_PARAMS)
    held = {name: px4.param(name) for name in asked}
    assert held == {name: float(value) for name, value in asked.items()}, held
