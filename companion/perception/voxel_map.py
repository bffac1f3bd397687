"""The world-frame voxel map (0.2 m) around the vehicle, with free-space clearing.

Each scan is downsampled to voxels with Open3D, and every voxel it hits gains evidence.
Voxels that the scan *saw through* lose evidence: a map voxel is projected into the organised
range image (rows are beams, columns are azimuths, both estimated from the scan itself, so no
sensor model is assumed), and if the measured range in that direction is beyond the voxel, the
beam passed through free space there. So a person who walks away is cleared within a few
scans, while what the sensor cannot see (above its field of view, hidden behind something)
keeps its evidence. Voxels outside a window around the vehicle are forgotten.

What an occupied voxel hands on is where its surface was measured, not its centre: the mean of
the points that fell in it (a running mean over the last ``surface_memory`` scans that hit it,
so that it follows the estimate's slow drift). A voxel centre can be up to half the voxel's
diagonal (0.17 m at 0.2 m) from the surface; eps kept from centres was a wall 0.31-0.42 m
away instead of 0.5 (issue 12). The mean of points on a plane lies on the plane, whatever the
grid's alignment; at an edge or corner it lies inside the surface's convex hull (nearer the
object than its outermost points by at most the surface's curvature over one voxel).
Each scan is downsampled with Open3D first (one mean per Open3D voxel); those means are then
averaged per map voxel, since Open3D's grid starts at the cloud's own corner, not ours.

Thin things. A 1 cm wire is hit only by the beams that happen to cross it, and the beams
beside it reach the ground or the wall behind: every scan "sees through" the wire's voxel
too. With one miss taken off per scan the campaign's world 3000171 lost the wire ahead every
other scan (mapped at 1.81 m when it was 1.16 m away), and the filter's nearest obstacle came
and went with it; the vehicle flew to 0.45 m of it (eps 0.5). So: what a scan hits it has not
seen through (hits win within a scan); the free-space test projects the voxel's measured
surface point, not its centre (an edge voxel's centre lies in the free space beside the
edge); and a voxel hit within ``hold_scans`` scans stays occupied whatever the misses say.
A moving person is then cleared ``hold_scans`` scans after the last return (0.5 s at 10 Hz).

Edges. A voxel's mean is the right point in front of a surface, not beside where it ends: a
vehicle level with a slab's lower edge (world 6000160 of the campaign) has the edge as its
nearest point, while the mean of the side face's points in that voxel lies up to half a voxel
above it. There the map's nearest point was 3.9-10.7 cm farther than the truth (five grid
offsets), and the vehicle came to 0.43 m (eps 0.5). So each voxel also keeps the running first
and second moments of its raw points (about its centre, over the same scans as the mean;
measured within ``SPREAD_RANGE_M`` of the sensor), and what it hands on near the vehicle is
the point nearest the vehicle of the box those moments describe: with ``mu`` and ``S`` the
points' mean and covariance, ``S = E diag(lambda) E^T``, the box is centred on ``mu`` with
axes ``E`` and half-extents ``a_k = sqrt(3 lambda_k)``, and for the vehicle at ``x``

    o = mu + E clip(E^T (x - mu), -a, a)

(then kept inside the voxel, where every one of its points lies; from ``BOX_FULL_M`` to
``BOX_NONE_M`` away the box shrinks to the mean, farther the mean is handed on). For points spread
uniformly over a segment of length ``L`` (std ``L / sqrt(12)``) the half-extent is ``L / 2``:
over a patch seen from beside, ``o`` is on the patch's edge; seen from in front it is the foot
of the perpendicular on the patch, moved towards the vehicle by ``sqrt(3)`` of the range
noise's std along the normal (about 1.7 cm at 1 cm noise: the cost in clearance on a wall).

Why a nearest point and not a farthest one. ``o`` is the projection onto a convex set, so
``|x - o|`` is the distance to that set and its gradient in ``x`` is ``(x - o) / |x - o|``:
exactly what the barrier's chain (13)-(14) takes a fixed obstacle point's to be. Between two
map publications the point handed on stays where it was while the true nearest point slides
along the box; the distance to the stale point differs from the box's only at second order in
the vehicle's displacement, and the projection is continuous in ``x``. A first version handed
on the ellipsoid's support point towards the vehicle, ``mu + sqrt(3) S u / sqrt(u^T S u)``;
for a wire's voxel (a long thin ellipsoid) that is the segment's end on the side ``u`` leans
to, which flips from one end to the other as the vehicle passes the perpendicular: at world
6000194's 1 cm wire h1 jumped 2.5 -> -2.3 at one publication and the vehicle came to 0.40 m
(0.52 m with plain means). It was reverted; this replaced it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

_BITS = 21
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
_ANGLE_REFRESH = 100
# The second moments' order in VoxelMap.moments: (row, column) of the 3x3 -> column.
_MOMENT_INDEX = {(0, 0): 0, (1, 1): 1, (2, 2): 2, (0, 1): 3, (0, 2): 4, (1, 2): 5}
_FIRST_AND_SECOND = [(0, None), (1, None), (2, None), *_MOMENT_INDEX]
# The boxes' nearest points within BOX_FULL_M of the vehicle, the means beyond BOX_NONE_M, and
# between them boxes shrunk linearly to their means: a point handed on never jumps as a
# voxel crosses a range.
BOX_FULL_M = 3.0
BOX_NONE_M = 4.0
# The spread is measured within this of the sensor: a voxel 3 m away has had the last
# (4 - 3) / 0.3 ~ 3 scans' spread at 3 m/s, of the eight its moments average.
SPREAD_RANGE_M = 4.0


@dataclass(frozen=True)
class MapConfig:
    voxel_m: float = 0.2
    window_m: float = 20.0
    hit: float = 1.0
    miss: float = 0.6
    max_evidence: float = 3.0
    occupied_threshold: float = 0.9
    surface_memory: int = 8  # scans over which a voxel's surface point is averaged
    # A voxel hit within this many scans is occupied whatever the scans that saw through it
    # say: a thin thing (a 1 cm wire, a twig) is hit by a beam only now and then, and the
    # beams beside it pass on to the far wall (module docstring, "Thin things").
    hold_scans: int = 5


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    idx = np.floor(points / voxel_m).astype(np.int64) + _OFFSET
    return (idx[:, 0] << (2 * _BITS)) | (idx[:, 1] << _BITS) | idx[:, 2]


def voxel_key_offset(di: int, dj: int, dk: int) -> int:
    """What to add to a :func:`voxel_keys` key for the voxel (di, dj, dk) cells away."""
    return (di << (2 * _BITS)) + (dj << _BITS) + dk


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
        # Sorted keys, and for each its evidence, its centre (kept so that a scan does not
        # recompute every centre of a forest's 60k voxels), its measured surface point and
        # the number of scans that point averages (capped at surface_memory).
        self.keys = np.empty(0, dtype=np.int64)
        self.evidence = np.empty(0)
        self.centers = np.empty((0, 3))
        self.surface = np.empty((0, 3))
        # Running means over the same scans of the raw points' x - c and (x - c)(x - c)^T
        # (x, y, z, then xx, yy, zz, xy, xz, yz), c the voxel's centre: the surface's spread
        # within the voxel (docstring, "Edges"), measured within SPREAD_RANGE_M of the sensor.
        self.spread = np.empty((0, 9))
        self.samples = np.empty(0)
        self.last_hit = np.empty(0, dtype=np.int64)  # the scan count at the last hit
        self.scans = 0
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
        hits, means, spread = scan_spread(
            pts, c.voxel_m, *scan_surface_points(pts, c.voxel_m), sensor_origin_ned
        )
        if ranges_m is not None and points_sensor_image is not None and self.keys.size:
            seen_free = self._seen_free(
                sensor_origin_ned, R_world_sensor, ranges_m, points_sensor_image
            )
            # What this scan hit it did not see through: beside a thin wire one beam lands in
            # the voxel while its neighbours pass on to the ground (the campaign's world
            # 3000171 lost the wire ahead every other scan, and the filter with it).
            seen_free[self._positions_of(hits)] = False
            self.evidence[seen_free] -= c.miss
        self.scans += 1
        self._add_hits(hits, means, spread)
        np.clip(self.evidence, 0.0, c.max_evidence, out=self.evidence)
        near = np.abs(self.centers - sensor_origin_ned).max(axis=1) <= c.window_m
        alive = ((self.evidence > 0.0) | self._held()) & near
        self.keys, self.evidence = self.keys[alive], self.evidence[alive]
        self.centers, self.surface = self.centers[alive], self.surface[alive]
        self.spread = self.spread[alive]
        self.samples, self.last_hit = self.samples[alive], self.last_hit[alive]

    def shifted(self, jump_ned: np.ndarray) -> VoxelMap:
        """This map in a frame moved by ``jump_ned`` (an estimator reset: the same world,
        every coordinate ``+ jump_ned``); evidence and hold kept, so what only older scans saw
        (a ceiling in the blind cone) survives the reset.

        Each voxel's content moves whole to the voxel that holds its moved surface point,
        and its moments are taken about that voxel's centre: with ``x' = x + J`` and the new
        centre ``c'``, ``delta = c + J - c'``, ``m1' = m1 + delta`` and
        ``m2' = m2 + m1 delta^T + delta m1^T + delta delta^T``. Two voxels that land in one
        (their surface points near a shared face) merge: evidence and the last hit their
        larger, the moments weighted by their samples. A jump off the grid moves a voxel's
        points across its new faces by up to a voxel; the box handed on is still clipped to
        the new voxel, so near a corner or an edge it can sit up to a voxel along the surface
        from where it was, until the next scans' hits average it back (``surface_memory``)."""
        c = self.config
        shifted = VoxelMap(c)
        shifted.scans = self.scans
        if not self.keys.size:
            return shifted
        jump = np.asarray(jump_ned, dtype=float)
        surface = self.surface + jump
        keys, inverse = np.unique(voxel_keys(surface, c.voxel_m), return_inverse=True)
        centers = voxel_centers(keys, c.voxel_m)
        delta = self.centers + jump - centers[inverse]
        first = self.spread[:, :3] + delta
        moments = np.empty_like(self.spread)
        moments[:, :3] = first
        old_first = self.spread[:, :3]
        for (i, j), k in _MOMENT_INDEX.items():
            moments[:, 3 + k] = (
                self.spread[:, 3 + k]
                + old_first[:, i] * delta[:, j]
                + delta[:, i] * old_first[:, j]
                + delta[:, i] * delta[:, j]
            )
        weight = np.maximum(self.samples, 1.0)
        total = np.bincount(inverse, weights=weight, minlength=keys.size)

        def weighted_mean(values: np.ndarray) -> np.ndarray:
            out = np.empty((keys.size, values.shape[1]))
            for column in range(values.shape[1]):
                sums = np.bincount(inverse, weights=weight * values[:, column], minlength=keys.size)
                out[:, column] = sums / total
            return out

        evidence = np.zeros(keys.size)
        np.maximum.at(evidence, inverse, self.evidence)
        last_hit = np.full(keys.size, np.iinfo(np.int64).min, dtype=np.int64)
        np.maximum.at(last_hit, inverse, self.last_hit)
        samples = np.bincount(inverse, weights=self.samples, minlength=keys.size)
        shifted.keys, shifted.evidence, shifted.centers = keys, evidence, centers
        shifted.surface = weighted_mean(surface)
        shifted.spread = weighted_mean(moments)
        shifted.samples = np.minimum(samples, c.surface_memory)
        shifted.last_hit = last_hit
        return shifted

    def _positions_of(self, keys: np.ndarray) -> np.ndarray:
        """Indices into the map of those of the sorted ``keys`` it already holds."""
        pos = np.searchsorted(self.keys, keys)
        inside = pos < self.keys.size
        pos = pos[inside]
        return pos[self.keys[pos] == keys[inside]]

    def _add_hits(self, hits: np.ndarray, means: np.ndarray, spread: np.ndarray) -> None:
        """Merge the sorted unique ``hits`` (with this scan's surface point, and its raw
        points' first and second moments, in each) into the sorted map (no re-sort)."""
        pos = np.searchsorted(self.keys, hits)
        known = np.zeros(hits.size, dtype=bool)
        inside = pos < self.keys.size
        known[inside] = self.keys[pos[inside]] == hits[inside]
        new, at = hits[~known], pos[~known]
        if new.size:
            self.keys = np.insert(self.keys, at, new)
            self.evidence = np.insert(self.evidence, at, 0.0)
            self.centers = np.insert(self.centers, at, voxel_centers(new, self.config.voxel_m), 0)
            self.surface = np.insert(self.surface, at, means[~known], 0)
            self.spread = np.insert(self.spread, at, spread[~known], 0)
            self.samples = np.insert(self.samples, at, 0.0)
            self.last_hit = np.insert(self.last_hit, at, 0)
        idx = np.searchsorted(self.keys, hits)
        self.last_hit[idx] = self.scans
        self.evidence[idx] += self.config.hit
        n = np.minimum(self.samples[idx] + 1.0, self.config.surface_memory)
        self.surface[idx] += (means - self.surface[idx]) / n[:, None]
        self.spread[idx] += (spread - self.spread[idx]) / n[:, None]
        self.samples[idx] = n

    def _seen_free(
        self,
        origin: np.ndarray,
        R_world_sensor: np.ndarray,
        ranges_m: np.ndarray,
        points_sensor_image: np.ndarray,
    ) -> np.ndarray:
        row_elev, col_azim = self._beam_angles(points_sensor_image)
        # Where the surface was measured, not the centre: an edge voxel's centre can lie in
        # the free space beside the edge, where the beams do pass.
        rel = (self.surface - origin) @ R_world_sensor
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

    def _held(self) -> np.ndarray:
        return self.scans - self.last_hit < self.config.hold_scans

    def occupied(self) -> np.ndarray:
        """Which voxels are occupied: enough evidence, or hit within ``hold_scans``."""
        return (self.evidence >= self.config.occupied_threshold) | self._held()

    def occupied_centers(self) -> np.ndarray:
        return self.centers[self.occupied()]

    def occupied_surface(self, toward_ned: np.ndarray | None = None) -> np.ndarray:
        """The measured surface point of each occupied voxel: its points' mean, or with
        ``toward_ned`` (the vehicle) the nearest point of the box
        their spread describes (docstring, Edges)."""
        occupied = self.occupied()
        mu = self.surface[occupied]
        if toward_ned is None or not mu.shape[0]:
            return mu
        # Far away a box moves a voxel's point by a few cm where that changes nothing the
        # filter does: the mean, at a tenth the cost.
        here = np.asarray(toward_ned, dtype=float)
        near = np.flatnonzero(_within(mu, here, BOX_NONE_M))
        out = mu.copy()
        index = np.flatnonzero(occupied)[near]
        r = np.linalg.norm(mu[near] - here, axis=1)
        share = np.clip((BOX_NONE_M - r) / (BOX_NONE_M - BOX_FULL_M), 0.0, 1.0)
        out[near] = _box_nearest(
            self.centers[index], self.spread[index], here, self.config.voxel_m, share
        )
        return out

    def nearest(self, position_ned: np.ndarray, count: int) -> np.ndarray:
        """The ``count`` occupied voxels' surface points closest to ``position_ned``."""
        return nearest_points(self.occupied_surface(position_ned), position_ned, count)


def scan_surface_points(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The sorted keys of the map voxels a scan hit, and the mean of its points in each.

    Open3D's downsampling first (one mean per voxel of its own grid, which starts at the
    cloud's corner), then those means averaged per map voxel.
    """
    if not points.size:
        return np.empty(0, dtype=np.int64), np.empty((0, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    down = np.asarray(cloud.voxel_down_sample(voxel_m).points)
    keys, inverse, counts = np.unique(
        voxel_keys(down, voxel_m), return_inverse=True, return_counts=True
    )
    means = np.empty((keys.size, 3))
    for axis in range(3):
        means[:, axis] = np.bincount(inverse, weights=down[:, axis], minlength=keys.size)
    means /= counts[:, None]
    return keys, means


def scan_spread(
    points: np.ndarray,
    voxel_m: float,
    keys: np.ndarray,
    means: np.ndarray,
    sensor_origin_ned: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scan's voxels with their surface point and spread: ``keys`` and ``means`` (from
    ``scan_surface_points``) joined by the voxels of the raw points within
    ``SPREAD_RANGE_M`` of the sensor; sorted keys, means, and for each the first and second
    moments about its centre (x, y, z, then xx, yy, zz, xy, xz, yz).

    Near the sensor, where the filter asks for a voxel's box, each voxel's mean and
    spread are its own raw points': one mean per cell of Open3D's own grid keeps none of a
    surface's spread, and a few points at an edge fall into a cell whose mean lies in the
    next voxel, so the edge's voxel was not hit at all. Farther (where no box is
    asked for before a few more scans) Open3D's downsampled means, with no spread."""
    first = means - voxel_centers(keys, voxel_m)
    spread = np.hstack((first, first[:, [0, 1, 2, 0, 0, 1]] * first[:, [0, 1, 2, 1, 2, 2]]))
    points = points[_within(points, sensor_origin_ned, SPREAD_RANGE_M)]
    if not points.size:
        return keys, means, spread
    raw, inverse, counts = np.unique(
        voxel_keys(points, voxel_m), return_inverse=True, return_counts=True
    )
    rel = points - voxel_centers(raw, voxel_m)[inverse]
    sums = np.empty((raw.size, 9))
    for k, (i, j) in enumerate(_FIRST_AND_SECOND):
        w = rel[:, i] if j is None else rel[:, i] * rel[:, j]
        sums[:, k] = np.bincount(inverse, weights=w, minlength=raw.size)
    sums /= counts[:, None]
    pos = np.minimum(np.searchsorted(raw, keys), raw.size - 1)
    far = raw[pos] != keys  # both sorted: no np.isin's sort
    joined = np.concatenate((keys[far], raw))
    order = np.argsort(joined)
    all_spread = np.vstack((spread[far], sums))[order]
    all_means = np.vstack((means[far], voxel_centers(raw, voxel_m) + sums[:, :3]))[order]
    return joined[order], all_means, all_spread


def _within(points: np.ndarray, center: np.ndarray, radius_m: float) -> np.ndarray:
    """Which of ``points`` lie within ``radius_m`` of ``center``."""
    d = points - center
    return np.einsum("ij,ij->i", d, d) <= radius_m * radius_m


def _box_nearest(
    centers: np.ndarray,
    spread: np.ndarray,
    here: np.ndarray,
    voxel_m: float,
    share: np.ndarray,
) -> np.ndarray:
    """Each voxel's point nearest ``here`` of the box its raw points' moments describe:
    ``mu + E clip(E^T (here - mu), -a, a)`` with ``S = E diag(lambda) E^T`` and
    ``a = share sqrt(3 lambda)`` (module docstring, "Edges"; ``share`` in [0, 1] per voxel, 0
    the mean), kept inside the voxel. ``spread`` holds the points' first and second moments
    about the voxel's centre."""
    first, second = spread[:, :3], spread[:, 3:]
    S = np.empty((centers.shape[0], 3, 3))
    for (i, j), k in _MOMENT_INDEX.items():
        S[:, i, j] = S[:, j, i] = second[:, k] - first[:, i] * first[:, j]
    lam, E = np.linalg.eigh(S)
    # Rounding can leave a flat patch's normal variance a hair below zero.
    half = np.sqrt(3.0 * np.maximum(lam, 0.0)) * share[:, None]
    local = np.einsum("nji,nj->ni", E, here - (centers + first))
    np.clip(local, -half, half, out=local)
    o = centers + first + np.einsum("nij,nj->ni", E, local)
    h = 0.5 * voxel_m
    return np.clip(o, centers - h, centers + h)


def nearest_points(points: np.ndarray, position_ned: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` rows of ``points`` closest to ``position_ned``."""
    if points.shape[0] <= count:
        return points
    d = np.einsum("ij,ij->i", points - position_ned, points - position_ned)
    return points[np.argpartition(d, count)[:count]]
