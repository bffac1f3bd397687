"""``companion sim-lidar``: scans at the mocked PX4's true pose, published over Zenoh as
PointCloud2 CDR on the configured key, stamped on the autopilot's clock (the mock's time),
which is the clock of the odometry the app interpolates poses from."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import numpy as np
import yaml

from ..edges.zenoh_session import zenoh_config
from ..perception.pointcloud import encode_pointcloud2
from .lidar import SimulatedLidar, lidar_model_of
from .scene import Scene
from .vehicle import quat_to_rot


def mock_pose(control_port: int) -> tuple[float, np.ndarray, np.ndarray]:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(0.5)
        s.sendto(b'{"cmd": "status"}', ("127.0.0.1", control_port))
        status = json.loads(s.recvfrom(1 << 16)[0])
    return status["t"], np.array(status["position_ned"]), quat_to_rot(np.array(status["q"]))


def run(
    scene_path: str,
    mock_control_port: int,
    key: str,
    listen: list[str],
    connect: list[str],
    rate_hz: float = 10.0,
    duration_s: float | None = None,
    zenoh_config_file: str = "",
) -> None:
    import zenoh

    spec = yaml.safe_load(Path(scene_path).read_text()).get("lidar") or {}
    lidar = SimulatedLidar(Scene.load(scene_path, threads=1), lidar_model_of(spec))
    session = zenoh.open(zenoh_config("peer", listen, connect, zenoh_config_file))
    publisher = session.declare_publisher(key)
    period = 1.0 / rate_hz
    start = next_scan = time.monotonic()
    try:
        while duration_s is None or time.monotonic() - start < duration_s:
            try:
                stamp, position, R = mock_pose(mock_control_port)
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)  # the mock is not up (yet)
                continue
            points = lidar.scan(position, R)
            publisher.put(encode_pointcloud2(points, stamp, "os_sensor", lidar.model.beams))
            next_scan += period
            time.sleep(max(0.0, next_scan - time.monotonic()))
    finally:
        session.close()
