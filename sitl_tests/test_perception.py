"""The vehicle knows the world only through the simulated LiDAR over Zenoh."""

from __future__ import annotations

import time

import numpy as np

from companion.sim.processes import SimLidarProcess, free_tcp_port

from .harness import wait_until

WALL_FACE_X = 3.0
SCENE = {
    "objects": [
        {"type": "box", "center": [WALL_FACE_X + 0.2, 0.0, -1.5], "size": [0.4, 8.0, 3.0]},
        {"type": "plane", "z": 0.0},
    ]
}


def start(tmp_path, mock_px4, start_app):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    app = start_app({"perception": {"enabled": True, "listen": [endpoint]}})
    lidar = SimLidarProcess(tmp_path, SCENE, mock_px4.control_port, endpoint)
    wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
    wait_until(lambda: (app.status()["clouds"] or 0) > 5, 20, "clouds to arrive")
    return app, lidar


def test_flown_at_a_wall_it_knows_only_through_the_lidar_it_stops(tmp_path, mock_px4, start_app):
    app, lidar = start(tmp_path, mock_px4, start_app)
    try:
        status = app.status()
        assert status["obstacles"] == 400
        assert not status["perception_stale"]
        xs = []
        end = time.monotonic() + 9.0
        while time.monotonic() < end:
            app.velocity([1.0, 0.0, 0.0])
            xs.append(mock_px4.status()["position_ned"][0])
            time.sleep(0.05)
        assert max(xs) > 1.0  # it did fly at the wall
        assert WALL_FACE_X - max(xs) >= 0.5, max(xs)
    finally:
        lidar.stop()


def test_stale_perception_brakes_to_a_hover(tmp_path, mock_px4, start_app):
    app, lidar = start(tmp_path, mock_px4, start_app)
    lidar.stop()
    wait_until(lambda: app.status()["perception_stale"], 3, "perception to go stale")
    end = time.monotonic() + 4.0
    speeds = []
    while time.monotonic() < end:
        app.velocity([0.0, 1.0, 0.0])  # ignored while blind
        speeds.append(np.linalg.norm(mock_px4.status()["velocity_ned"][:2]))
        time.sleep(0.05)
    assert max(speeds[-20:]) < 0.2
    assert "event=perception_stale" in app.log()
