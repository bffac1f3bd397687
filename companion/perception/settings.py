"""What the perception child is started with: plain values it can be pickled with, made
from the configuration's ``perception`` section in one place (``perception_settings``)."""

from __future__ import annotations

from dataclasses import dataclass

from .cloud_keys import cloud_keys


@dataclass(frozen=True)
class PerceptionSettings:
    zenoh_mode: str
    listen: list[str]
    connect: list[str]
    keys: list[str]  # the bridge's key and/or rmw_zenoh's (cloud_keys.py)
    R_body_sensor: list
    t_body_sensor_m: list
    min_range_m: float
    max_range_m: float
    self_box_min_m: tuple
    self_box_max_m: tuple
    voxel_m: float
    window_m: float
    obstacle_count: int
    cpu_policy: str = "batch"
    blind_cone_half_fov_deg: float | None = 45.0
    direction_bin_deg: float | None = 10.0
    obstacles_per_direction: int = 1
    log_clouds: bool = False
    zenoh_config_file: str = ""
    min_usable_share: float = 0.01


def perception_settings(pc, log_clouds: bool) -> PerceptionSettings:
    """The validated ``perception`` section (config.PerceptionSection) as the child's settings."""
    return PerceptionSettings(
        zenoh_mode=pc.zenoh_mode,
        listen=list(pc.listen),
        connect=list(pc.connect),
        keys=cloud_keys(pc.key, pc.ros2_topic, pc.ros2_domain),
        R_body_sensor=[list(row) for row in pc.sensor_rotation_body],
        t_body_sensor_m=list(pc.sensor_translation_body_m),
        min_range_m=pc.min_range_m,
        max_range_m=pc.max_range_m,
        min_usable_share=pc.min_usable_share,
        self_box_min_m=tuple(pc.self_box_min_m),
        self_box_max_m=tuple(pc.self_box_max_m),
        voxel_m=pc.voxel_m,
        window_m=pc.window_m,
        obstacle_count=pc.obstacle_count,
        cpu_policy=pc.cpu_policy,
        blind_cone_half_fov_deg=pc.blind_cone_half_fov_deg,
        direction_bin_deg=pc.direction_bin_deg,
        obstacles_per_direction=pc.obstacles_per_direction,
        log_clouds=log_clouds,
        zenoh_config_file=pc.zenoh_config_file,
    )
