"""A simulated Ouster OS0-64: 64 beams over 90 degrees vertical, 1024 columns, 10 Hz, range
noise and a maximum range, ray-cast with Open3D against a scene at the vehicle's true pose.

It produces what ouster-ros publishes: an organised 64 x 1024 PointCloud2 in the sensor frame,
with zeros where a beam saw nothing, stamped with the time of the scan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import Scene


@dataclass(frozen=True)
class LidarModel:
    beams: int = 64
    columns: int = 1024
    vertical_fov_deg: float = 90.0
    max_range_m: float = 50.0
    range_noise_m: float = 0.01

    def directions_sensor(self) -> np.ndarray:
        """(beams, columns, 3) unit rays in the sensor frame (x forward, y right, z down)."""
        half = np.radians(self.vertical_fov_deg) / 2
        elev = np.linspace(half, -half, self.beams)  # row 0 looks up (negative z in FRD)
        azim = np.linspace(0.0, 2 * np.pi, self.columns, endpoint=False)
        E, A = np.meshgrid(elev, azim, indexing="ij")
        return np.stack((np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), -np.sin(E)), axis=-1)


def lidar_model_of(spec) -> LidarModel:
    """The model of a scenario's ``LidarSpec`` (or any mapping with the same fields)."""
    values = spec if isinstance(spec, dict) else spec.model_dump()
    return LidarModel(**values)


class SimulatedLidar:
    def __init__(self, scene: Scene, model: LidarModel | None = None, seed: int = 0) -> None:
        self.scene = scene
        self.model = model or LidarModel()
        self.rays_sensor = self.model.directions_sensor().reshape(-1, 3)
        self._rays_sensor32 = self.rays_sensor.astype(np.float32)
        # One (N, 6) float32 buffer of [origin, direction] rows, refilled per scan and handed
        # to Open3D without a copy: building it afresh in float64 cost a third of a scan.
        self._rays = np.empty((len(self.rays_sensor), 6), dtype=np.float32)
        self.rng = np.random.default_rng(seed)

    def scan(self, position_ned: np.ndarray, R_world_sensor: np.ndarray) -> np.ndarray:
        """(beams * columns, 3) float32 points in the sensor frame, zeros for no return."""
        rays = self._rays
        rays[:, :3] = np.asarray(position_ned, dtype=np.float32)
        np.matmul(self._rays_sensor32, np.asarray(R_world_sensor, dtype=np.float32).T,
                  out=rays[:, 3:])  # fmt: skip
        t = self.scene.cast_prepared(rays)
        m = self.model
        hit = t <= m.max_range_m  # inf (no surface) compares False
        if m.range_noise_m > 0:
            t += m.range_noise_m * self.rng.standard_normal(t.shape, dtype=np.float32)
        t[~hit] = 0.0
        return self._rays_sensor32 * t[:, None]
