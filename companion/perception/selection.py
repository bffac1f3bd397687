"""Which map points the filter sees: the nearest surface in every direction.

The composite barrier (15) is evaluated on at most ``count`` points per tick. Taking the
``count`` nearest voxels hid what mattered: in a corridor with a floor and a ceiling the 400
nearest all lay within 1.3-1.6 m, and the end wall entered the set 1.37 m away, when the
barrier at 1.5 m/s needed it from 2.3 m (issue 12). And many near-equal points of one surface
sink the soft-min: with N points at the same ``s`` (15) gives ``h1 = gamma s - (gamma/kappa)
ln N``, so a floor of 400 voxels read as an obstacle a good deal nearer than it is.

So the sphere of directions around the vehicle is cut into bins of about ``bin_deg`` (bands
of elevation, each cut into as many azimuth sectors as keep the bins about square), and each
bin contributes its ``per_bin`` nearest points, at any range the map holds. Every surface the
vehicle could fly into is then represented by its nearest point in each direction it covers,
however much nearer floor there is elsewhere; a surface counts once per bin it covers, not
once per voxel. The overall nearest point is always in (it is the nearest of its bin), so
``h1 <= gamma s_min`` (the composite stays a lower bound of the nearest surface's barrier) is
kept. If there are more bins than ``count``, the nearest ``count`` of the chosen are kept.

Stopping distance. Flying at ``v`` straight at a surface with ``a = 0`` (d.v = -r v), the
obstacle's ``nu2`` of (14) at range ``r`` is

    nu2(r) = p0 p1 r^2 + 2 (p0 + p1) v r + 2 v^2 - p0 p1 eps^2,

and the filter must act once it falls to zero, at its larger root ``r_stop``
(:func:`barrier_range_m`). At the paper's p0 = -3, p1 = -2, eps = 0.5: 2.28 m at
1.5 m/s, 4.37 m at 3 m/s. In a bin centred on the horizon a floor ``z`` below first appears
at ``z / tan(bin_deg / 2)`` (a floor 1.3 m below at 10 deg bins: 14.9 m), so the surface
ahead is in the set well before ``r_stop``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DirectionBins:
    """Bins of about ``bin_deg`` by ``bin_deg`` on the sphere of directions (world frame)."""

    bin_deg: float = 10.0
    per_bin: int = 1

    def __post_init__(self) -> None:
        if not (0.5 <= self.bin_deg <= 90.0):
            raise ValueError(f"bin_deg = {self.bin_deg}: must be within 0.5-90 degrees")
        if self.per_bin < 1:
            raise ValueError(f"per_bin = {self.per_bin}: must be >= 1")

    @property
    def bands(self) -> int:
        return max(1, round(180.0 / self.bin_deg))

    def sectors_per_band(self) -> np.ndarray:
        """Azimuth sectors in each elevation band (south pole first): about square bins."""
        width = math.pi / self.bands
        centre = -math.pi / 2 + (np.arange(self.bands) + 0.5) * width
        return np.maximum(1, np.round(2 * math.pi * np.cos(centre) / width)).astype(np.int64)

    def bin_of(self, rel_ned: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The bin index of each direction ``rel_ned`` (rows, with norms ``r`` > 0)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            up = np.clip(-rel_ned[:, 2] / r, -1.0, 1.0)
        elevation = np.arcsin(up)
        band = np.clip(
            ((elevation + math.pi / 2) / (math.pi / self.bands)).astype(np.int64),
            0,
            self.bands - 1,
        )
        sectors = self.sectors_per_band()
        first = np.concatenate(([0], np.cumsum(sectors)[:-1]))
        azimuth = np.arctan2(rel_ned[:, 1], rel_ned[:, 0])
        n = sectors[band]
        sector = ((azimuth + math.pi) / (2 * math.pi) * n).astype(np.int64) % n
        return first[band] + sector


def select_per_direction(
    points_ned: np.ndarray, position_ned: np.ndarray, count: int, bins: DirectionBins
) -> np.ndarray:
    """The ``per_bin`` nearest of ``points_ned`` in each direction bin around
    ``position_ned``, at most ``count`` of them (the nearest, if more)."""
    if points_ned.shape[0] == 0:
        return points_ned
    rel = points_ned - position_ned
    r = np.sqrt(np.einsum("ij,ij->i", rel, rel))
    b = bins.bin_of(rel, np.maximum(r, 1e-12))
    if bins.per_bin == 1:  # the nearest of each bin: a scatter-min, no sort
        nearest_r = np.full(int(b.max()) + 1, np.inf)
        np.minimum.at(nearest_r, b, r)
        chosen = np.flatnonzero(r == nearest_r[b])
        if chosen.size > count:
            chosen = chosen[np.argpartition(r[chosen], count - 1)[:count]]
        return points_ned[chosen]
    # Sorted by bin, then by range within it (one float key sorts faster than a lexsort).
    order = np.argsort(b * (float(r.max()) + 1.0) + r, kind="stable")
    b_sorted = b[order]
    # The rank of each point within its bin, nearest first.
    starts = np.flatnonzero(np.r_[True, b_sorted[1:] != b_sorted[:-1]])
    group_start = np.repeat(starts, np.diff(np.r_[starts, b_sorted.size]))
    rank = np.arange(b_sorted.size) - group_start
    chosen = order[rank < bins.per_bin]
    if chosen.size > count:
        chosen = chosen[np.argpartition(r[chosen], count - 1)[:count]]
    return points_ned[chosen]


def barrier_range_m(speed_m_s: float, p0: float, p1: float, eps_m: float) -> float:
    """The range at which a surface approached head-on at ``speed_m_s`` (no acceleration)
    makes its ``nu2`` (14) zero: the filter must have it in its set from farther than this.

    ``nu2(r) = p0 p1 r^2 + 2 (p0 + p1) v r + 2 v^2 - p0 p1 eps^2`` (with d.v = -r v, d.a = 0);
    its larger root.
    """
    a = p0 * p1
    b = 2.0 * (p0 + p1) * speed_m_s
    c = 2.0 * speed_m_s**2 - a * eps_m**2
    return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
