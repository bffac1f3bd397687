"""The perception child seen from the app: restarted when it dies, within a budget."""

from __future__ import annotations

import time

import numpy as np

from companion.perception.process import PerceptionProcess, PerceptionSettings
from companion.sim.processes import free_tcp_port


def _settings(listen: list[str]) -> PerceptionSettings:
    return PerceptionSettings(
        zenoh_mode="peer", listen=listen, connect=[], keys=["ouster/points"],
        R_body_sensor=np.eye(3).tolist(), t_body_sensor_m=[0.0, 0.0, 0.0],
        min_range_m=0.3, max_range_m=50.0, self_box_min_m=(-0.3, -0.3, -0.2),
        self_box_max_m=(0.3, 0.3, 0.2), voxel_m=0.2, window_m=20.0, obstacle_count=400,
    )  # fmt: skip


def _wait(condition, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return False


def test_a_child_that_keeps_dying_is_restarted_three_times_then_given_up(caplog):
    """A child that cannot start (its Zenoh endpoint is not an address) dies at once, every
    time: three restarts within the minute, then none, and the log says so."""
    perception = PerceptionProcess(_settings(["tcp/256.1.1.1:1"]), lambda s, f: None)
    perception.RESTART_DELAY_S = 0.05
    with caplog.at_level("WARNING", logger="companion.perception"):
        perception.start()
        try:
            assert _wait(lambda: perception.failed, 60.0), perception.restarts
        finally:
            perception.stop()
    assert len(perception.restarts) == PerceptionProcess.MAX_RESTARTS
    assert caplog.text.count("event=perception_process_gone") == PerceptionProcess.MAX_RESTARTS + 1
    assert "event=perception_restarted restarts_in_window=3" in caplog.text
    assert "event=perception_failed" in caplog.text
    assert not perception.alive()


def test_a_restarted_child_starts_in_the_frame_the_app_is_in():
    """Two estimator resets followed, then the child dies: the new child's sets carry frame
    2, the app's, so the app takes them (obstacle_source.py) instead of refusing every one."""
    import zenoh

    from companion.edges.zenoh_session import zenoh_config
    from companion.perception.pointcloud import encode_pointcloud2
    from companion.sim.lidar import LidarModel, SimulatedLidar
    from companion.sim.scene import Scene

    from .conftest import matched_publisher

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    frames: list[int] = []
    perception = PerceptionProcess(_settings([endpoint]), lambda s, f: frames.append(f))
    perception.RESTART_DELAY_S = 0.05
    sensor = zenoh.open(zenoh_config("peer", [], [endpoint]))
    wall = {"type": "box", "center": [3.0, 0.0, -1.5], "size": [0.4, 8.0, 3.0]}
    lidar = SimulatedLidar(Scene([wall]), LidarModel(columns=256))
    here = np.array([0.0, 0.0, -1.3])
    clock = [0.0]

    def one_set() -> None:
        """Poses around a scan's stamp, then the scan, until a set comes back."""
        count = len(frames)
        publisher = matched_publisher(sensor, "ouster/points")
        end = time.monotonic() + 20.0
        while len(frames) == count and time.monotonic() < end:
            clock[0] += 0.1
            perception.add_pose(clock[0] - 0.05, here, np.eye(3))
            perception.add_pose(clock[0] + 0.05, here, np.eye(3))
            time.sleep(0.05)
            cloud = encode_pointcloud2(lidar.scan(here, np.eye(3)), clock[0], "os_sensor", 64)
            publisher.put(cloud)
            time.sleep(0.2)
        publisher.undeclare()
        assert len(frames) > count, "no set from the child"

    perception.start()
    try:
        one_set()
        assert frames[-1] == 0
        perception.reset_map(np.array([1.0, 0.0, 0.0]))
        perception.reset_map(None)
        one_set()
        assert frames[-1] == 2  # the child followed both
        perception._process.kill()
        assert _wait(lambda: bool(perception.restarts) and perception.alive(), 30.0)
        one_set()
        assert frames[-1] == 2  # the new child starts in the app's frame
        assert perception.clouds >= 3  # counted across children
        # A reset the map cannot follow (here a jump of two numbers): dropped, and on.
        perception.reset_map(np.array([1.0, 2.0]))
        one_set()
        assert frames[-1] == 3
        # A pose thread that dies would leave the child blind for good: it exits instead.
        perception._poses.put(("not", "a pose"))
        assert _wait(lambda: len(perception.restarts) == 2 and perception.alive(), 30.0)
        one_set()
        assert frames[-1] == 3
    finally:
        perception.stop()
        sensor.close()
