"""The world-frame voxel map (0.2 m) around the vehicle, with free-space clearing.

Each scan is downsampled to voxels with Open3D, and every voxel it hits gains evidence.
Voxels that the scan *saw through* lose evidence: a map voxel is projected into the organised
range image (rows are beams, columns are azimuths, both estimated from the scan itself, so no
sensor model is assumed), and if the measured range in that direction is beyond the voxel, the
beam passed through free space there. So a person who walks away is cleared within a few
scans, while what the sensor cannot see (above its field of view, hidden behind something)
keeps its evidence. Voxels outside a window around the vehicle are forgotten.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

_BITS = 21
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
_ANGLE_REFRESH = 100


@dataclass(frozen=True)
class MapConfig:
    voxel_m: float = 0.2
    window_m: float = 20.0
    hit: float = 1.0
    miss: float = 0.6
    max_evidence: float = 3.0
    occupied_threshold: float = 0.9


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    idx = np.floor(points / voxel_m).astype(np.int64) + _OFFSET
    return (idx[:, 0] << (2 * _BITS)) | (idx[:, 1] << _BITS) | idx[:, 2]


def _wrap_pi(angle_rad: np.ndarray) -> np.ndarray:
    return (angle_rad + np.pi) % (2 * np.pi) - np.pi


def _nearest_sorted(values: np.ndarray, queries: np.ndarray, wrap: bool) -> np.ndarray:
    """Index into ``values`` of the entry nearest each query (angles wrap when ``wrap``)."""
    order = np.argsort(values)
    v = values[order]
    pos = (
        np.clip(np.searchsorted(v, queries), 1, len(v) - 1)
        if len(v) > 1
        else np.zeros(len(queries), dtype=int)
    )
    if len(v) == 1:
        return order[pos]
    left, right = v[pos - 1], v[pos]
    d_left, d_right = np.abs(queries - left), np.abs(right - queries)
    best = np.where(d_left <= d_right, pos - 1, pos)
    if wrap:  # beyond the last column comes the first one
        d_best = np.minimum(d_left, d_right)
        d_first = np.abs(_wrap_pi(queries - v[0]))
        d_last = np.abs(_wrap_pi(queries - v[-1]))
        best = np.where(d_first < d_best, 0, best)
        best = np.where((d_last < d_best) & (d_last <= d_first), len(v) - 1, best)
    return order[best]


def voxel_centers(keys: np.ndarray, voxel_m: float) -> np.ndarray:
    idx = np.stack(((keys >> (2 * _BITS)) & _MASK, (keys >> _BITS) & _MASK, keys & _MASK), axis=1)
    return (idx - _OFFSET + 0.5) * voxel_m


class VoxelMap:
    def __init__(self, config: MapConfig | None = None) -> None:
        self.config = config or MapConfig()
        # Sorted keys, and for each its evidence and its centre (kept so that a scan does not
        # recompute every centre of a forest's 60k voxels).
        self.keys = np.empty(0, dtype=np.int64)
        self.evidence = np.empty(0)
        self.centers = np.empty((0, 3))
        self._angles: tuple[tuple[int, ...], np.ndarray, np.ndarray] | None = None
        self._angle_age = 0

    def integrate(
        self,
        points_world: np.ndarray,
        sensor_origin_ned: np.ndarray,
        R_world_sensor: np.ndarray,
        ranges_m: np.ndarray | None = None,
        points_sensor_image: np.ndarray | None = None,
    ) -> None:
        """Add one scan. ``ranges_m`` (rows x cols, inf where no return) and the organised
        sensor-frame points enable free-space clearing; without them only hits are added."""
        c = self.config
        pts = np.asarray(points_world, dtype=np.float64)
        if pts.size:
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
            down = np.asarray(cloud.voxel_down_sample(c.voxel_m).points)
            hits = np.unique(voxel_keys(down, c.voxel_m))
        else:
            hits = np.empty(0, dtype=np.int64)
        if ranges_m is not None and points_sensor_image is not None and self.keys.size:
            seen_free = self._seen_free(
                sensor_origin_ned, R_world_sensor, ranges_m, points_sensor_image
            )
            self.evidence[seen_free] -= c.miss
        self._add_hits(hits)
        np.clip(self.evidence, 0.0, c.max_evidence, out=self.evidence)
        near = np.abs(self.centers - sensor_origin_ned).max(axis=1) <= c.window_m
        alive = (self.evidence > 0.0) & near
        self.keys, self.evidence = self.keys[alive], self.evidence[alive]
        self.centers = self.centers[alive]

    def _add_hits(self, hits: np.ndarray) -> None:
        """Merge the sorted unique ``hits`` into the sorted map (no re-sort of the map)."""
        pos = np.searchsorted(self.keys, hits)
        known = np.zeros(hits.size, dtype=bool)
        inside = pos < self.keys.size
        known[inside] = self.keys[pos[inside]] == hits[inside]
        new, at = hits[~known], pos[~known]
        if new.size:
            self.keys = np.insert(self.keys, at, new)
            self.evidence = np.insert(self.evidence, at, 0.0)
            self.centers = np.insert(self.centers, at, voxel_centers(new, self.config.voxel_m), 0)
        self.evidence[np.searchsorted(self.keys, hits)] += self.config.hit

    def _seen_free(
        self,
        origin: np.ndarray,
        R_world_sensor: np.ndarray,
        ranges_m: np.ndarray,
        points_sensor_image: np.ndarray,
    ) -> np.ndarray:
        row_elev, col_azim = self._beam_angles(points_sensor_image)
        rel = (self.centers - origin) @ R_world_sensor
        dist = np.linalg.norm(rel, axis=1)
        v_elev = np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1]))
        v_azim = np.arctan2(rel[:, 1], rel[:, 0])
        good_rows = np.flatnonzero(np.isfinite(row_elev))
        good_cols = np.flatnonzero(np.isfinite(col_azim))
        if not good_rows.size or not good_cols.size:
            return np.zeros(self.keys.size, dtype=bool)
        r_idx = good_rows[_nearest_sorted(row_elev[good_rows], v_elev, wrap=False)]
        c_idx = good_cols[_nearest_sorted(col_azim[good_cols], v_azim, wrap=True)]
        # Inside the vertical field of view only: outside it the scan says nothing.
        in_fov = (v_elev >= np.nanmin(row_elev) - 0.02) & (v_elev <= np.nanmax(row_elev) + 0.02)
        measured = ranges_m[r_idx, c_idx]
        return in_fov & np.isfinite(measured) & (measured > dist + self.config.voxel_m)

    def _beam_angles(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Elevation of each row and azimuth of each column of the organised image.

        They are the sensor's beam geometry, the same in every scan: estimated from the
        returns themselves, and re-estimated every ``_ANGLE_REFRESH`` scans (or when a row or
        column was still unknown) rather than each time.
        """
        cached = self._angles
        if (
            cached is not None
            and cached[0] == p.shape[:2]
            and self._angle_age < _ANGLE_REFRESH
            and np.isfinite(cached[1]).all()
            and np.isfinite(cached[2]).all()
        ):
            self._angle_age += 1
            return cached[1], cached[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            valid = np.isfinite(p).all(axis=-1) & (np.abs(p).sum(axis=-1) > 1e-6)
            elev = np.where(valid, np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1])), 0.0)
            counts_r = valid.sum(axis=1)
            row_elev = np.where(counts_r > 0, elev.sum(axis=1) / np.maximum(counts_r, 1), np.nan)
            unit = np.where(valid, np.exp(1j * np.arctan2(p[..., 1], p[..., 0])), 0.0)
            col_azim = np.angle(unit.sum(axis=0))
            col_azim[~valid.any(axis=0)] = np.nan
        self._angles = (p.shape[:2], row_elev, col_azim)
        self._angle_age = 0
        return row_elev, col_azim

    def occupied_centers(self) -> np.ndarray:
        return self.centers[self.evidence >= self.config.occupied_threshold]

    def nearest(self, position_ned: np.ndarray, count: int) -> np.ndarray:
        """The ``count`` occupied voxel centres closest to ``position_ned``."""
        return nearest_points(self.occupied_centers(), position_ned, count)


def nearest_points(points: np.ndarray, position_ned: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` rows of ``points`` closest to ``position_ned``."""
    if points.shape[0] <= count:
        return points
    d = np.einsum("ij,ij->i", points - position_ned, points - position_ned)
    return points[np.argpartition(d, count)[:count]]
