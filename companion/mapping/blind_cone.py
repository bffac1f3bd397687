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

An overhang, in one sector: a slab, a crown or a lintel whose edge is seen at the cone's edge
on one side only is no surface around the cone, yet it may reach over the vehicle, and an
edge just beside the vertical path is seen only once the vehicle is level with it. Climbing
at 1.5-2.3 m/s past the edge of a 4 m canopy box 0.6 m to the side came to 0.36 m, and into
one above, to 0 m (campaign worlds 618 and 999). No speed bound can help: a point a distance
rho beside the vertical path is first seen at a gap of rho tan(90 deg - half FOV), rho sqrt(2)
away at 45 degrees, so for rho near (eps + hull) / sqrt(2) there is no braking distance left
at any speed. What sets an overhang apart from a wall or a trunk at the cone's edge is what
lies beneath it (above it, for the lower cone): a vertical surface continues in the voxels
directly below its edge voxel, which are in view; an underside has nothing there. So an edge
voxel with no occupied voxel in the ``support_voxels`` directly beneath it (on the side of
the vehicle) is taken as a surface that continues across the cone in its own sector: a
wedge of the footprint disc, that sector's, at its height. Conservative on purpose: a lamp
or a beam beside the vehicle stops a climb beneath it until the vehicle moves aside.
"""

from __future__ import annotations

import math

import numpy as np

from .voxel_map import voxel_key_offset, voxel_keys


def _disc_offsets(radius_m: float, spacing_m: float) -> np.ndarray:
    n = math.floor(radius_m / spacing_m + 1e-9)
    r = spacing_m * np.arange(-n, n + 1)  # centred: one point directly above (below)
    X, Y = np.meshgrid(r, r)
    keep = radius_m**2 + 1e-9 >= X**2 + Y**2
    return np.column_stack((X[keep], Y[keep]))


def _sector_of(north_m: np.ndarray, east_m: np.ndarray, sectors: int) -> np.ndarray:
    azimuth = np.arctan2(east_m, north_m)
    return ((azimuth + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors


def _footprint_radius(
    height_m: float, half_fov_rad: float, spacing_m: float, max_m: float
) -> float:
    """The radius of the disc the blind cone cuts from a surface ``height_m`` away."""
    return min(max(height_m / math.tan(half_fov_rad), spacing_m), max_m)


def _beneath_offsets(side: int, depth_voxels: int) -> np.ndarray:
    return np.array(
        [
            voxel_key_offset(di, dj, side * dk)
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            for dk in range(1, depth_voxels + 1)
        ],
        dtype=np.int64,
    )


def _at_height(
    offsets: np.ndarray, position_ned: np.ndarray, side: float, height_m: float
) -> np.ndarray:
    return np.column_stack(
        (
            position_ned[0] + offsets[:, 0],
            position_ned[1] + offsets[:, 1],
            np.full(len(offsets), position_ned[2] - side * height_m),
        )
    )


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
    support_voxels: int = 2,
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
    sector = _sector_of(d[:, 0], d[:, 1], sectors)
    keys = voxel_keys(occupied_ned, spacing_m) if support_voxels > 0 else None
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
        disc_height = np.inf
        if seen.size >= min_sectors:  # around the cone: a ceiling, a canopy or the ground
            height = disc_height = float(seen[min_sectors - 1])
            offsets = _disc_offsets(
                _footprint_radius(height, half_fov_rad, spacing_m, max_radius_m), spacing_m
            )
            patches.append(_at_height(offsets, position_ned, side, height))
        if keys is None:
            continue
        edge = np.flatnonzero(mask)
        # NED: beneath an underside (side +1) is down, +z. The 3 x 3 columns, not one: a
        # leaning trunk or a sloped wall steps sideways a voxel within two.
        beneath = keys[edge][:, None] + _beneath_offsets(int(side), support_voxels)[None, :]
        overhang = edge[~np.isin(beneath, keys).any(axis=1)]
        if overhang.size == 0:
            continue
        lowest = np.full(sectors, np.inf)
        np.minimum.at(lowest, sector[overhang], np.abs(up[overhang]))
        for s in np.flatnonzero(lowest < disc_height):  # not behind the disc
            height = float(lowest[s])
            offsets = _disc_offsets(
                _footprint_radius(height, half_fov_rad, spacing_m, max_radius_m), spacing_m
            )
            in_sector = _sector_of(offsets[:, 0], offsets[:, 1], sectors) == s
            in_sector |= np.hypot(offsets[:, 0], offsets[:, 1]) <= spacing_m + 1e-9
            patches.append(_at_height(offsets[in_sector], position_ned, side, height))
    return np.vstack(patches) if patches else np.empty((0, 3))
