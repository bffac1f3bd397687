"""LiDAR in over Zenoh: the newest PointCloud2 only, decoded, mapped, handed to the filter.

Two ways a ROS 2 system puts ouster-ros's clouds on Zenoh, both CDR with its encapsulation
header (the same bytes), and either or both may be subscribed (``cloud_keys``):
  - zenoh-bridge-ros2dds (DDS middleware, the bridge beside it): the key is the topic's name
    without its leading slash, ``ouster/points`` (``perception.key``);
  - rmw_zenoh (ROS 2's own Zenoh middleware): ``<domain>/<topic>/<DDS type>/<type hash>``,
    here ``0/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_...``
    (``perception.ros2_topic``, ``perception.ros2_domain``; ``cloud_keys.py``).

Each subscriber's callback keeps only the newest cloud (one slot, replaced), so a slow
consumer never builds a queue. A worker thread decodes it, places it in the world with the
pose at the scan's stamp, integrates it into the voxel map and publishes the nearest occupied
voxels as an immutable ObstacleSet; the control loop never waits for any of it. Bad clouds
are rejected, counted, and logged at most once a second.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh

from ..core.obstacles import ObstacleSet
from ..edges.zenoh_session import NewestSample
from .blind_cone import blind_cone_points
from .pointcloud import CloudDecodeError, CloudFilter, decode_pointcloud2
from .selection import DirectionBins, select_per_direction
from .transform import Extrinsics, PoseHistory, sensor_to_world
from .voxel_map import (
    MapConfig,
    VoxelMap,
    nearest_points,
    voxel_keys,
)

log = logging.getLogger("companion.lidar")


@dataclass
class PerceptionStats:
    clouds: int = 0
    rejected: int = 0
    no_pose: int = 0
    last_reason: str = ""
    pipeline_s: list[float] = field(default_factory=list)


LOG_CLOUD_VOXEL_M = 0.4


def decimate(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point per occupied voxel of side ``voxel_m``: the mean of its points, so that
    the logged scan stays on the surfaces it saw (a voxel's centre is up to 0.35 m off them,
    and scripts/map_on_truth.py measures the map's placement on these)."""
    points = points.reshape(-1, 3)
    _keys, inverse, counts = np.unique(
        voxel_keys(points, voxel_m), return_inverse=True, return_counts=True
    )
    inverse = inverse.ravel()
    means = [np.bincount(inverse, weights=points[:, i]) / counts for i in range(3)]
    return np.column_stack(means).astype(np.float32)


def selection_of(bin_deg: float | None, per_bin: int) -> DirectionBins | None:
    """The configured selection (``perception.direction_bin_deg``); None: the nearest N."""
    return None if bin_deg is None else DirectionBins(float(bin_deg), int(per_bin))


class PerceptionWorker:
    def __init__(
        self,
        session: zenoh.Session | None,
        keys: str | list[str],
        poses: PoseHistory,
        publish: Callable[[ObstacleSet], None],
        vehicle_position: Callable[[], np.ndarray | None],
        extrinsics: Extrinsics,
        cloud_filter: CloudFilter,
        map_config: MapConfig,
        obstacle_count: int,
        blind_cone_half_fov_rad: float | None = None,
        selection: DirectionBins | None = None,
        clock: Callable[[], float] = time.monotonic,
        cloud_sink: Callable[[np.ndarray, float], None] | None = None,
        cloud_period_s: float = 1.0,
    ) -> None:
        # No session: clouds are handed to process() directly (the fast simulation).
        self.newest = NewestSample()
        self.keys = [keys] if isinstance(keys, str) else list(keys)
        self.subscribers = (
            []
            if session is None
            else [session.declare_subscriber(k, self.newest.put) for k in self.keys]
        )
        self.clock = clock
        # For the flight log: now and then, the scan in the world frame, decimated.
        self.cloud_sink = cloud_sink
        self.cloud_period_s = cloud_period_s
        self._last_cloud_s = -math.inf
        self.poses = poses
        self.poses_lock = threading.Lock()
        self.publish = publish
        self.vehicle_position = vehicle_position
        self.extrinsics = extrinsics
        self.filter = cloud_filter
        self.map = VoxelMap(map_config)
        # Held while a scan is integrated: an estimator reset's shift reads the whole map, and
        # read mid-integration its arrays disagree in length (a crash of the pose thread, CI).
        self.map_lock = threading.Lock()
        self.map_generation = 0  # counts reset_map(): a scan mapped before one is not published
        self.published_generation = 0
        self.count = obstacle_count
        self.blind_cone_half_fov_rad = blind_cone_half_fov_rad
        self.selection = selection
        self.stats = PerceptionStats()
        self._stop = False
        self._last_log = 0.0
        self.thread = threading.Thread(target=self._run, name="perception", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        self._stop = True
        self.newest.close()

    def add_pose(self, stamp_s: float, position_ned: np.ndarray, R: np.ndarray) -> None:
        with self.poses_lock:
            order = self.poses.add(stamp_s, position_ned, R)
        if order == "reset":
            log.warning(
                "event=pose_history_reset stamp_s=%.3f reason='odometry clock jumped back'",
                stamp_s,
            )

    def reset_map(self, jump_ned: np.ndarray | None = None) -> None:
        """The estimate's frame moved (an estimator reset): the map and the poses move with
        it by ``jump_ned`` (``VoxelMap.shifted``), or with None (the frame turned) are
        dropped and mapping starts again. A scan being mapped meanwhile, placed in the old
        frame, is not published (``map_generation``)."""
        with self.poses_lock, self.map_lock:
            if jump_ned is None:
                self.poses = PoseHistory(self.poses.horizon_s)
                self.map = VoxelMap(self.map.config)
            else:
                self.poses.shift(jump_ned)
                self.map = self.map.shifted(jump_ned)
            self.map_generation += 1
        if jump_ned is None:
            log.warning("event=map_reset reason='estimator reset with a turn'")
        else:
            log.warning(
                "event=map_shifted jump_ned_m=%s reason='estimator reset'",
                np.round(np.asarray(jump_ned, dtype=float), 3).tolist(),
            )

    def _reject(self, reason: str) -> None:
        self.stats.rejected += 1
        self.stats.last_reason = reason
        now = time.monotonic()
        if now - self._last_log >= 1.0:
            self._last_log = now
            log.warning(
                "event=cloud_rejected reason=%r rejected_total=%d", reason, self.stats.rejected
            )

    def _run(self) -> None:
        while not self._stop:
            payload = self.newest.take()
            if payload is None:
                continue
            try:
                self.process(payload.to_bytes())
            except Exception as exc:  # never let one cloud kill perception
                self._reject(f"unexpected {type(exc).__name__}: {exc}")

    def process(self, payload: bytes) -> ObstacleSet | None:
        t0 = time.perf_counter()
        try:
            cloud = decode_pointcloud2(payload, self.filter)
        except CloudDecodeError as exc:
            self._reject(str(exc))
            return None
        with self.poses_lock:
            pose = self.poses.at(cloud.stamp_s)
            vmap, generation = self.map, self.map_generation
        if pose is None:
            self.stats.no_pose += 1
            self._reject(f"no pose at the scan's stamp {cloud.stamp_s:.3f} s")
            return None
        position, R = pose
        world = sensor_to_world(cloud.points_sensor, self.extrinsics, position, R)
        R_ws = R @ self.extrinsics.R_body_sensor
        origin = R @ self.extrinsics.t_body_sensor_m + position
        with self.map_lock:
            vmap.integrate(world, origin, R_ws, cloud.ranges_m, cloud.points_image)
        now = self.clock()
        if self.cloud_sink is not None and now - self._last_cloud_s >= self.cloud_period_s:
            self._last_cloud_s = now
            self.cloud_sink(decimate(world, LOG_CLOUD_VOXEL_M), cloud.stamp_s)
        latest = self.vehicle_position()  # newer than the scan's pose, when there is one
        here = position if latest is None else latest
        occupied = vmap.occupied_surface(toward_ned=here)
        if self.blind_cone_half_fov_rad is not None:
            virtual = blind_cone_points(
                occupied, here, self.blind_cone_half_fov_rad, spacing_m=vmap.config.voxel_m
            )
            occupied = np.vstack((occupied, virtual))
        if self.selection is None:
            chosen = nearest_points(occupied, here, self.count)
        else:
            chosen = select_per_direction(occupied, here, self.count, self.selection)
        obstacles = ObstacleSet.from_points(chosen, stamp_s=self.clock())
        if generation != self.map_generation:
            return None  # mapped in the frame an estimator reset has just left
        self.published_generation = generation  # the frame this set is in (the child sends it)
        self.publish(obstacles)
        self.stats.clouds += 1
        self.stats.pipeline_s.append(time.perf_counter() - t0)
        if len(self.stats.pipeline_s) > 10_000:
            del self.stats.pipeline_s[:5_000]
        return obstacles
