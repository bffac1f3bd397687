"""Clouds exactly as ouster-ros publishes them, on both ways ROS 2 puts them on Zenoh.

ouster-ros (ROS 2 driver, ``point_type: original``) publishes ``ouster_ros::Point``, a PCL point
``EIGEN_ALIGN16 { PCL_ADD_POINT4D; float intensity; uint32 t; uint16 reflectivity; uint16
ring; uint16 ambient; uint32 range; }``: fields x, y, z (float32 at 0, 4, 8; 4 bytes of
padding), intensity (float32 at 16), t (uint32 ns at 20), reflectivity (uint16 at 24), ring
(uint16 at 26), ambient (uint16 at 28), range (uint32 mm at 32), point_step 48, organised as
pixels_per_column x columns_per_frame (64 x 1024 for an OS0-64 in 1024x10, 128 x 2048 for an
OS0-128 in 2048x10), row 0 the top beam, no return as a zero point. Its frames: ``os_sensor``
(x forward, away from the connector; y left; z up) and ``os_lidar`` (turned 180 deg about z,
its origin 36.18 mm above os_sensor's on an OS0); ``point_cloud_frame`` chooses which the
cloud is in.

Keys: zenoh-bridge-ros2dds carries the DDS sample on ``ouster/points``; rmw_zenoh on
``<domain>/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/<type hash>`` with an attachment
(sequence number, source timestamp, publisher gid). Both payloads are the same CDR bytes.
"""

from __future__ import annotations

import struct
import threading
import time

import numpy as np
import pytest

from companion.core.obstacles import ObstacleSet
from companion.perception.cloud_keys import cloud_keys
from companion.perception.pointcloud import _TYPESTORE, POINTCLOUD2, CloudFilter, decode_pointcloud2
from companion.perception.transform import Extrinsics, PoseHistory, sensor_to_world
from companion.perception.voxel_map import MapConfig
from companion.perception.worker import PerceptionWorker, selection_of
from companion.sim.lidar import LidarModel, SimulatedLidar
from companion.sim.scene import Scene

from .conftest import matched_publisher

FLOAT32, UINT32, UINT16 = 7, 6, 4
OUSTER_ROS_FIELDS = (
    ("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32), ("intensity", 16, FLOAT32),
    ("t", 20, UINT32), ("reflectivity", 24, UINT16), ("ring", 26, UINT16),
    ("ambient", 28, UINT16), ("range", 32, UINT32),
)  # fmt: skip
POINT_STEP = 48
OS0_LIDAR_ORIGIN_M = 0.03618  # os_sensor -> os_lidar, along z (up)
# FRD body <- os_sensor (upright, at the body origin) and <- os_lidar: what a user configures.
R_BODY_OS_SENSOR = np.diag([1.0, -1.0, -1.0])
R_BODY_OS_LIDAR = R_BODY_OS_SENSOR @ np.diag([-1.0, -1.0, 1.0])
T_BODY_OS_LIDAR = R_BODY_OS_SENSOR @ np.array([0.0, 0.0, OS0_LIDAR_ORIGIN_M])
RIHS = "RIHS01_" + "9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"
WALL = {"type": "box", "center": [3.0, 0.0, -1.5], "size": [0.4, 8.0, 3.0]}  # face at 2.8


def in_ouster_frame(points_frd: np.ndarray, frame_id: str) -> np.ndarray:
    """Sensor-frame returns (the simulator's: x forward, y right, z down) as ouster-ros gives
    them in ``frame_id``; zero points (no return) stay zero, as ouster-ros leaves them."""
    none = ~points_frd.any(axis=1)
    p = points_frd @ R_BODY_OS_SENSOR.T  # os_sensor = diag(1, -1, -1) FRD
    if frame_id == "os_lidar":
        p = (p - [0.0, 0.0, OS0_LIDAR_ORIGIN_M]) @ np.diag([-1.0, -1.0, 1.0]).T
    p[none] = 0.0
    return p


def ouster_ros_cloud(points: np.ndarray, height: int, width: int, stamp_s: float,
                     frame_id: str) -> bytes:  # fmt: skip
    """CDR of a PointCloud2 laid out as ouster-ros's ``original`` point type."""
    dtype = np.dtype({
        "names": [f[0] for f in OUSTER_ROS_FIELDS],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2", "<u2", "<u2", "<u4"],
        "offsets": [f[1] for f in OUSTER_ROS_FIELDS],
        "itemsize": POINT_STEP,
    })  # fmt: skip
    record = np.zeros(height * width, dtype=dtype)
    record["x"], record["y"], record["z"] = points[:, 0], points[:, 1], points[:, 2]
    record["range"] = np.round(np.linalg.norm(points, axis=1) * 1000.0)
    record["ring"] = np.repeat(np.arange(height), width)
    record["t"] = np.tile(np.arange(width) * (100_000_000 // width), height)
    record["intensity"] = 100.0
    record["reflectivity"], record["ambient"] = 40, 300
    PF = _TYPESTORE.types["sensor_msgs/msg/PointField"]
    Header = _TYPESTORE.types["std_msgs/msg/Header"]
    Time = _TYPESTORE.types["builtin_interfaces/msg/Time"]
    sec = int(stamp_s)
    msg = _TYPESTORE.types[POINTCLOUD2](
        header=Header(stamp=Time(sec=sec, nanosec=round((stamp_s - sec) * 1e9)),
                      frame_id=frame_id),
        height=height, width=width,
        fields=[PF(name=n, offset=o, datatype=d, count=1) for n, o, d in OUSTER_ROS_FIELDS],
        is_bigendian=False, point_step=POINT_STEP, row_step=POINT_STEP * width,
        data=np.frombuffer(record.tobytes(), dtype=np.uint8), is_dense=True,
    )  # fmt: skip
    return bytes(_TYPESTORE.serialize_cdr(msg, POINTCLOUD2))


def rmw_zenoh_attachment(sequence: int) -> bytes:
    """rmw_zenoh's attachment: sequence number (int64), source timestamp (int64 ns), gid."""
    return struct.pack("<qq", sequence, time.time_ns()) + bytes([16]) + bytes(range(16))


def _scan(beams: int, columns: int, position: np.ndarray) -> np.ndarray:
    lidar = SimulatedLidar(
        Scene([WALL, {"type": "plane", "z": 0.0, "size": 40}]),
        LidarModel(beams=beams, columns=columns, range_noise_m=0.0),
    )
    return lidar.scan(position, np.eye(3)).astype(np.float64)  # fmt: skip


@pytest.mark.parametrize("frame_id", ["os_sensor", "os_lidar"])
def test_either_frame_with_its_extrinsics_puts_the_wall_where_it_is(frame_id):
    position = np.array([0.0, 0.0, -1.3])
    raw = in_ouster_frame(_scan(64, 1024, position), frame_id)
    cloud = decode_pointcloud2(ouster_ros_cloud(raw, 64, 1024, 5.0, frame_id), CloudFilter())
    assert (cloud.height, cloud.width, cloud.frame_id) == (64, 1024, frame_id)
    assert cloud.dropped_invalid > 0  # the sky: zero points, dropped
    if frame_id == "os_sensor":
        extrinsics = Extrinsics(R_BODY_OS_SENSOR, np.zeros(3))
    else:
        extrinsics = Extrinsics(R_BODY_OS_LIDAR, T_BODY_OS_LIDAR)
    world = sensor_to_world(cloud.points_sensor, extrinsics, position, np.eye(3))
    wall = world[np.abs(world[:, 1]) < 1.0]
    wall = wall[wall[:, 2] < -0.2]  # off the floor
    assert wall[:, 0].min() == pytest.approx(2.8, abs=0.02)
    floor = world[np.hypot(world[:, 0], world[:, 1]) < 2.0]
    assert np.median(floor[:, 2]) == pytest.approx(0.0, abs=0.02)  # below it, not above


@pytest.mark.parametrize("layout", [(64, 1024), (128, 2048)], ids=["os0-64x1024", "os0-128x2048"])
@pytest.mark.parametrize("style", ["zenoh-bridge-ros2dds", "rmw_zenoh"])
def test_ouster_ros_clouds_arrive_on_either_key_style(sessions, layout, style):
    drone, sensor = sessions
    beams, columns = layout
    if style == "rmw_zenoh":
        keys = cloud_keys(None, "/ouster/points", 0)
        publish_on = f"0/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/{RIHS}"
    else:
        keys = cloud_keys("ouster/points", None, 0)
        publish_on = "ouster/points"
    published: list[ObstacleSet] = []
    got = threading.Event()

    def publish(obstacles: ObstacleSet) -> None:
        published.append(obstacles)
        got.set()

    position = np.array([0.0, 0.0, -1.3])
    worker = PerceptionWorker(
        drone, keys, PoseHistory(), publish, lambda: position,
        Extrinsics(R_BODY_OS_LIDAR, T_BODY_OS_LIDAR), CloudFilter(), MapConfig(), 400,
        selection=selection_of(10.0, 1),  # the app's default: the nearest per direction
    )  # fmt: skip
    worker.add_pose(9.0, position, np.eye(3))
    worker.add_pose(11.0, position, np.eye(3))
    worker.start()
    try:
        pub = matched_publisher(sensor, publish_on)
        raw = in_ouster_frame(_scan(beams, columns, position), "os_lidar")
        # As a sensor does, at 10 Hz until one is mapped: Zenoh may drop a 12.6 MB sample
        # (an OS0-128 cloud) whose fragments do not fit its queue at once on a busy machine,
        # as it would drop a best-effort DDS sample.
        for k in range(100):
            payload = ouster_ros_cloud(raw, beams, columns, 10.0 + k * 0.005, "os_lidar")
            assert len(payload) > beams * columns * POINT_STEP
            if style == "rmw_zenoh":
                pub.put(payload, attachment=rmw_zenoh_attachment(k + 1))
            else:
                pub.put(payload)
            if got.wait(0.1):
                break
        assert got.is_set(), f"no obstacle set from {publish_on}"
    finally:
        worker.stop()
    assert worker.stats.clouds >= 1
    assert worker.stats.rejected == 0
    obstacles = published[0]
    d = np.linalg.norm(obstacles.points_ned - position, axis=1)
    # The nearest mapped surface: the floor where the lower blind cone (45 deg) ends.
    assert d.min() == pytest.approx(1.3 * np.sqrt(2.0), abs=0.15)
    ahead = obstacles.points_ned[(obstacles.points_ned[:, 2] < -0.3)]
    assert ahead[:, 0].min() == pytest.approx(2.8 + 0.1, abs=0.15)  # the face's voxels


def test_rmw_zenoh_keys_of_another_domain_or_type_are_not_taken(sessions):
    drone, sensor = sessions
    received: list = []
    worker = PerceptionWorker(
        drone, cloud_keys(None, "/ouster/points", 0), PoseHistory(), received.append,
        lambda: None, Extrinsics.identity(), CloudFilter(), MapConfig(), 400,
    )  # fmt: skip
    worker.start()
    try:
        # Once the worker's subscription is known, the keys below would reach it if it took them.
        accepted_key = f"0/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/{RIHS}"
        taken = matched_publisher(sensor, accepted_key)
        raw = in_ouster_frame(_scan(16, 256, np.array([0.0, 0.0, -1.3])), "os_sensor")
        payload = ouster_ros_cloud(raw, 16, 256, 10.0, "os_sensor")
        for key in (
            f"1/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/{RIHS}",  # domain 1
            f"0/ouster/points/sensor_msgs::msg::dds_::LaserScan_/{RIHS}",  # another type
            f"0/other/points/sensor_msgs::msg::dds_::PointCloud2_/{RIHS}",  # another topic
            "ouster/points",  # the bridge's key: not configured here
        ):
            sensor.put(key, payload)
        time.sleep(1.0)
        assert worker.stats.clouds == 0
        assert worker.stats.rejected == 0
        taken.put(payload)
        deadline = time.monotonic() + 10
        while worker.stats.clouds + worker.stats.no_pose == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert worker.stats.clouds + worker.stats.no_pose == 1  # this one is taken
    finally:
        worker.stop()
