"""Surfaces in the LiDAR's blind cones, assumed where the sensor cannot look.

A horizontally mounted OS0-64 sees +-45 degrees about the horizon: directly above and below
the vehicle there are cones it never observes. A ceiling (or a canopy) is then only seen as a
ring at the cone's edge, the ring shrinks as the vehicle climbs, and each scan reveals points
nearer than the last, faster than the barrier can brake for: the adversarial forest scenario
flew through a canopy that way. So an occupied voxel seen near the edge of a blind cone is
taken as a surface that continues across it: virtual obstacle points fill the cone's
footprint directly above (below) the vehicle at the height of the nearest such voxel. A few
points would not do: the composite barrier is a soft minimum, and a handful of points above
weighs little against hundreds of ground points the vehicle is climbing away from.

Both cones: below is the same problem mirrored. In the forest the adversary held the
vehicle over one spot and then drove it down into ground it only saw as a shrinking ring
(a collision with the filter on, upper cone only). Filling the lower cone too had made the
hallway climb away from its own floor at the paper's kappa of 20; at the default 50 it does
not. Conservative on purpose: a branch seen at the cone's edge also stops a climb beneath it.
Elevation is measured in the world frame (the sensor is assumed mounted level, as the
default extrinsics are).

A surface, not an obstacle beside the vehicle: the edge voxels must surround the cone, in at
least ``min_sectors`` of eight azimuth sectors, and the fill goes at the height by which that
many sectors have a voxel. A pillar or a box passed at the cone's edge (one sector) made a
virtual floor or ceiling at its own height in the hallway; a ceiling, a canopy or the ground
surround it.
"""

from __future__ import annotations

import math

import numpy as np


def _disc_offsets(radius_m: float, spacing_m: float) -> np.ndarray:
    r = np.arange(-radius_m, radius_m + 1e-9, spacing_m)
    X, Y = np.meshgrid(r, r)
    keep = radius_m**2 + 1e-9 >= X**2 + Y**2
    return np.column_stack((X[keep], Y[keep]))


def blind_cone_points(
    occupied_ned: np.ndarray,
    position_ned: np.ndarray,
    half_fov_rad: float,
    spacing_m: float = 0.2,
    margin_rad: float = math.radians(10.0),
    max_height_m: float = 10.0,
    max_radius_m: float = 2.0,
    sides: tuple[str, ...] = ("above", "below"),
    sectors: int = 8,
    min_sectors: int = 4,
) -> np.ndarray:
    """(K, 3) virtual points filling the blind cones' footprints, above and/or below.

    The surface is put at the height of the nearest occupied voxel seen within
    ``margin_rad`` of a cone's edge, and filled at voxel spacing across the disc the cone
    cuts from it (radius height / tan(half FOV), at most ``max_radius_m``), so that it
    weighs in the composite barrier as a ceiling the sensor had seen would.
    """
    if occupied_ned.shape[0] == 0:
        return np.empty((0, 3))
    d = occupied_ned - position_ned
    rho = np.hypot(d[:, 0], d[:, 1])
    up = -d[:, 2]  # NED: above is negative z
    elevation = np.arctan2(np.abs(up), rho)
    at_edge = (elevation >= half_fov_rad - margin_rad) & (np.abs(up) <= max_height_m)
    azimuth = np.arctan2(d[:, 1], d[:, 0])
    sector = ((azimuth + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors
    patches = []
    for name, side in (("above", 1.0), ("below", -1.0)):
        if name not in sides:
            continue
        mask = at_edge & (side * up > 0)
        if not np.any(mask):
            continue
        nearest_per_sector = np.full(sectors, np.inf)
        np.minimum.at(nearest_per_sector, sector[mask], np.abs(up[mask]))
        seen = np.sort(nearest_per_sector[np.isfinite(nearest_per_sector)])
        if seen.size < min_sectors:
            continue  # not around the cone: an obstacle beside the vehicle, not a surface
        height = float(seen[min_sectors - 1])
        radius = min(max(height / math.tan(half_fov_rad), spacing_m), max_radius_m)
        offsets = _disc_offsets(radius, spacing_m)
        patch = np.column_stack(
            (
                position_ned[0] + offsets[:, 0],
                position_ned[1] + offsets[:, 1],
                np.full(len(offsets), position_ned[2] - side * height),
            )
        )
        patches.append(patch)
    return np.vstack(patches) if patches else np.empty((0, 3))
