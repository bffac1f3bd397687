"""Teleop from a ground station over Zenoh, through the real app and the mocked PX4."""

from __future__ import annotations

import time

import numpy as np

from companion.sim.processes import free_tcp_port
from companion.teleop.message import TeleopMessage
from companion.teleop.zenoh_link import TeleopPublisher

from .harness import wait_until

KEY = "test/teleop/ground"


def test_teleop_over_zenoh_flies_then_a_silent_link_hovers_and_garbage_is_refused(
    mock_px4, start_app
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    app = start_app({"teleop": {"source": "zenoh", "zenoh": {"listen": [endpoint], "key": KEY}}})
    wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
    ground = TeleopPublisher("peer", [], [endpoint], KEY)
    try:
        time.sleep(1.0)  # the session connects
        end = time.monotonic() + 3.0
        while time.monotonic() < end:  # forward at 1 m/s in the heading frame (north)
            ground.put(TeleopMessage((1.0, 0.0, 0.0), 0.0, "heading"))
            time.sleep(0.05)
        assert mock_px4.status()["velocity_ned"][0] > 0.5
        assert app.status()["teleop"] == "ok"
        ground.publisher.put(b'{"velocity_m_s": [50, 0, 0]}')  # refused: too fast
        ground.publisher.put(b"not json")
        # The ground station goes silent: after teleop.timeout_s the vehicle brakes to a hover.
        wait_until(lambda: app.status()["teleop"] == "timeout", 3, "the teleop timeout")
        time.sleep(3.0)
        speed = np.linalg.norm(mock_px4.status()["velocity_ned"][:2])
        assert speed < 0.15, speed
        log = app.log()
        assert "event=teleop_inactive source=zenoh reason=timeout action=hover" in log
        assert "event=teleop_rejected" in log
    finally:
        ground.close()


def test_a_released_dead_man_is_an_immediate_hover(mock_px4, start_app) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    app = start_app({"teleop": {"source": "zenoh", "zenoh": {"listen": [endpoint], "key": KEY}}})
    wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
    ground = TeleopPublisher("peer", [], [endpoint], KEY)
    try:
        time.sleep(1.0)
        for _ in range(40):
            ground.put(TeleopMessage((0.0, 1.0, 0.0), 0.0, "ned"))
            time.sleep(0.05)
        for _ in range(40):  # still sending, sticks still deflected, dead-man released
            ground.put(TeleopMessage((0.0, 1.0, 0.0), 0.0, "ned", enable=False))
            time.sleep(0.05)
        assert app.status()["teleop"] == "deadman_released"
        assert np.linalg.norm(mock_px4.status()["velocity_ned"][:2]) < 0.3
    finally:
        ground.close()
