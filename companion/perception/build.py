"""The one place a PerceptionWorker is put together from settings: by the perception child
(process.py, with a Zenoh session) and by the fast simulation (no session, clouds handed to
``process``), so both run the same pipeline with the same configuration."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ..core.obstacles import ObstacleSet
from .pointcloud import CloudFilter
from .settings import PerceptionSettings
from .transform import Extrinsics, PoseHistory
from .voxel_map import MapConfig
from .worker import PerceptionWorker, selection_of


def build_worker(
    s: PerceptionSettings,
    session,
    publish: Callable[[ObstacleSet], None],
    vehicle_position: Callable[[], np.ndarray | None],
    clock: Callable[[], float] = time.monotonic,
    cloud_sink: Callable[[np.ndarray, float], None] | None = None,
) -> PerceptionWorker:
    """The worker for ``s``; ``session`` None: no subscription (clouds via ``process``)."""
    blind_cone = s.blind_cone_half_fov_deg
    return PerceptionWorker(
        session,
        s.keys,
        PoseHistory(),
        publish,
        vehicle_position,
        Extrinsics(np.array(s.R_body_sensor), np.array(s.t_body_sensor_m)),
        CloudFilter(
            s.min_range_m, s.max_range_m, s.self_box_min_m, s.self_box_max_m, s.min_usable_share
        ),
        MapConfig(voxel_m=s.voxel_m, window_m=s.window_m),
        s.obstacle_count,
        None if blind_cone is None else math.radians(blind_cone),
        selection_of(s.direction_bin_deg, s.obstacles_per_direction),
        clock=clock,
        cloud_sink=cloud_sink,
    )
