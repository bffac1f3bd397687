"""LiDAR over real Zenoh (loopback, free ports): sim OS0-64 -> CDR -> decode -> map -> set."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zenoh

from companion.core.obstacles import ObstacleSet
from companion.edges.zenoh_session import zenoh_config
from companion.perception.pointcloud import CloudFilter, encode_pointcloud2
from companion.perception.transform import Extrinsics, PoseHistory
from companion.perception.voxel_map import MapConfig
from companion.perception.worker import PerceptionWorker, decimate
from companion.sim.lidar import LidarModel, SimulatedLidar
from companion.sim.processes import free_tcp_port
from companion.sim.scene import Scene

from .conftest import matched_publisher


def test_round_trip_walls_arrive_as_the_filter_obstacles(sessions):
    drone, sensor = sessions
    published: list[ObstacleSet] = []
    got = threading.Event()

    def publish(obstacles: ObstacleSet) -> None:
        published.append(obstacles)
        got.set()

    position = np.array([0.0, 0.0, -1.3])
    worker = PerceptionWorker(
        drone,
        "ouster/points",
        PoseHistory(),
        publish,
        lambda: position,
        Extrinsics.identity(),
        CloudFilter(),
        MapConfig(),
        400,
    )
    worker.add_pose(9.0, position, np.eye(3))
    worker.add_pose(11.0, position, np.eye(3))
    worker.start()
    pub = matched_publisher(sensor, "ouster/points")
    wall = {"type": "box", "center": [3.0, 0.0, -1.5], "size": [0.4, 8.0, 3.0]}
    lidar = SimulatedLidar(Scene([wall]), LidarModel())
    pub.put(b"\x00\x01garbage")  # rejected and counted, nothing else lost
    pub.put(encode_pointcloud2(lidar.scan(position, np.eye(3)), 10.0, "os_sensor", 64))
    assert got.wait(10.0), f"no obstacle set was published ({worker.stats})"
    obstacles = published[-1]
    assert obstacles.count == 400
    d = np.linalg.norm(obstacles.points_ned - position, axis=1)
    assert d.min() == pytest.approx(2.8 - 0.1, abs=0.2)  # the wall's face at x = 2.8
    assert np.abs(obstacles.points_ned[:, 0] - 2.9).max() <= 0.2
    worker.stop()
    assert worker.stats.clouds == 1


def test_scans_without_a_pose_are_refused(sessions):
    drone, _ = sessions
    worker = PerceptionWorker(
        drone,
        "ouster/points",
        PoseHistory(),
        lambda o: None,
        lambda: None,
        Extrinsics.identity(),
        CloudFilter(),
        MapConfig(),
        400,
    )
    payload = encode_pointcloud2(np.ones((64 * 4, 3)), 5.0, "os_sensor", 64)
    assert worker.process(payload) is None
    assert worker.stats.no_pose == 1
    assert worker.process(b"not cdr") is None
    assert worker.stats.rejected == 2


def test_client_mode_through_a_router():
    """perception.zenoh_mode: client, connecting to a router (here a router-mode session)."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = zenoh.open(zenoh_config("router", [endpoint], []))
    drone = zenoh.open(zenoh_config("client", [], [endpoint]))
    sensor = zenoh.open(zenoh_config("client", [], [endpoint]))
    try:
        sub = drone.declare_subscriber("ouster/points", zenoh.handlers.RingChannel(1))
        pub = matched_publisher(sensor, "ouster/points")
        other = sensor.declare_publisher("other/points")
        other.put(b"not for us")
        pub.put(b"cloud")
        end = time.monotonic() + 5
        sample = None
        while sample is None and time.monotonic() < end:
            sample = sub.try_recv()
            time.sleep(0.02)
        assert sample is not None
        assert sample.payload.to_bytes() == b"cloud"  # the other key never arrives here
    finally:
        sensor.close()
        drone.close()
        router.close()


def test_a_blind_cloud_is_rejected_with_why_and_publishes_nothing(caplog):
    """Issue 13, item 1: no new obstacle set, so perception goes stale and the app brakes."""
    published: list[ObstacleSet] = []
    worker = PerceptionWorker(
        None,
        "ouster/points",
        PoseHistory(),
        published.append,
        lambda: None,
        Extrinsics.identity(),
        CloudFilter(),
        MapConfig(),
        400,
    )
    worker.add_pose(4.0, np.zeros(3), np.eye(3))
    worker.add_pose(6.0, np.zeros(3), np.eye(3))
    blind = encode_pointcloud2(np.full((64 * 16, 3), np.nan), 5.0, "os_sensor", 64)
    with caplog.at_level("WARNING", logger="companion.lidar"):
        assert worker.process(blind) is None
    assert published == []
    assert worker.stats.rejected == 1
    assert worker.stats.clouds == 0
    assert "blind: 0 of 1024 returns usable" in worker.stats.last_reason
    assert "event=cloud_rejected" in caplog.text
    assert "blind" in caplog.text


def _worker(published: list) -> PerceptionWorker:
    return PerceptionWorker(
        None, "ouster/points", PoseHistory(), published.append, lambda: None,
        Extrinsics.identity(), CloudFilter(), MapConfig(), 400,
    )  # fmt: skip


@pytest.mark.parametrize(("jump", "kept"), [((1.3, -0.7, 0.05), True), (None, False)])
def test_an_estimator_reset_moves_the_map_or_without_a_translation_drops_it(jump, kept):
    """A wall and a post behind the vehicle, mapped; the estimate jumps by J: the map moves
    by J (the post, which the next scan does not see, is still there, at its place + J), and
    a scan mapped from the new frame's pose adds to it. A reset with a turn drops the map."""
    wall = {"type": "box", "center": [3.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]}
    post = {"type": "cylinder", "center": [-2.0, 0.0, -1.5], "radius": 0.1, "height": 3.0}
    lidar = SimulatedLidar(Scene([wall, post]), LidarModel(columns=512))
    lidar_later = SimulatedLidar(Scene([wall]), LidarModel(columns=512))  # the post hidden
    truth = np.array([0.0, 0.0, -1.3])
    published: list[ObstacleSet] = []
    worker = _worker(published)
    for k in range(3):
        worker.add_pose(0.1 * k, truth, np.eye(3))
        worker.process(encode_pointcloud2(lidar.scan(truth, np.eye(3)), 0.1 * k, "s", 64))
    assert worker.published_generation == 0
    worker.reset_map(None if jump is None else np.array(jump))
    offset = np.zeros(3) if jump is None else np.array(jump)
    estimate = truth + offset  # where PX4 now says the vehicle is: the same place
    if jump is None:  # the poses went with the map
        old_scan = encode_pointcloud2(lidar.scan(truth, np.eye(3)), 0.2, "s", 64)
        assert worker.process(old_scan) is None
    worker.add_pose(1.0, estimate, np.eye(3))
    worker.add_pose(1.2, estimate, np.eye(3))
    after = worker.process(encode_pointcloud2(lidar_later.scan(truth, np.eye(3)), 1.1, "s", 64))
    assert after is not None
    assert worker.published_generation == 1
    points = after.points_ned - offset  # back in the world
    to_wall = np.abs(points[:, 0] - 3.0) < 0.05
    assert to_wall.any()  # the wall, where the scan puts it in the new frame
    post_seen = np.linalg.norm(points[:, :2] - [-2.0, 0.0], axis=1) < 0.15
    assert post_seen.any() == kept
    if kept:  # a scan stamped before the reset, mapped after it, is placed in the new frame
        late = worker.process(encode_pointcloud2(lidar.scan(truth, np.eye(3)), 0.15, "s", 64))
        assert late is not None
        world = late.points_ned - offset
        face = (np.abs(world[:, 1]) < 2.5) & (world[:, 2] < -0.3)  # the wall's span, off the floor
        assert (np.abs(world[face, 0] - 3.0) < 0.05).any()
        placed_in_old_frame = np.abs(world[face, 0] - (3.0 - offset[0])) < 0.1
        assert not placed_in_old_frame.any()


def test_resets_that_arrive_while_scans_are_mapped_never_break_the_map():
    """In the child, resets come on the pose thread while the perception thread integrates
    scans; a shift that read the map mid-integration found its arrays of different lengths
    and killed the pose thread (CI: the child lived on, blind, and the vehicle stayed
    braked). Scans and resets at once, many times: every reset leaves a whole map."""
    room = [
        {"type": "box", "center": [3.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]},
        {"type": "box", "center": [-3.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]},
        {"type": "cylinder", "center": [0.0, 2.0, -1.5], "radius": 0.1, "height": 3.0},
    ]
    lidar = SimulatedLidar(Scene(room), LidarModel(columns=512))
    published: list[ObstacleSet] = []
    worker = _worker(published)
    position = np.array([0.0, 0.0, -1.3])
    scans = [lidar.scan(position + np.array([0.05 * k, 0.0, 0.0]), np.eye(3)) for k in range(4)]
    errors: list[BaseException] = []
    done = threading.Event()

    def resets() -> None:
        rng = np.random.default_rng(3)
        try:
            while not done.is_set():
                worker.reset_map(rng.uniform(-0.3, 0.3, 3))
                time.sleep(0.001)
        except BaseException as exc:  # the test reports it
            errors.append(exc)

    thread = threading.Thread(target=resets)
    thread.start()
    try:
        for k in range(40):
            worker.add_pose(0.1 * k, position, np.eye(3))
            worker.process(encode_pointcloud2(scans[k % len(scans)], 0.1 * k, "s", 64))
    finally:
        done.set()
        thread.join()
    assert not errors, errors
    assert worker.map_generation > 10  # the resets did arrive among the scans
    sizes = {len(worker.map.keys), len(worker.map.surface), len(worker.map.spread)}
    assert len(sizes) == 1, sizes


def test_the_logged_scan_stays_on_the_surfaces_it_saw():
    """The flight log's decimated scan (one point a 0.4 m cell) is each cell's mean, on a wall
    where the wall is: a cell's centre would put it up to 0.2 m off it (the map-vs-truth
    measure of docs/px4.md reads these)."""
    rng = np.random.default_rng(3)
    wall = np.column_stack(
        (np.full(5000, 2.93), rng.uniform(-3, 3, 5000), rng.uniform(-2, 0, 5000))
    )
    logged = decimate(wall, 0.4)
    assert 50 < len(logged) < 200
    np.testing.assert_allclose(logged[:, 0], 2.93, atol=1e-5)
