"""Surfaces in the LiDAR's blind cones, assumed where the sensor cannot look.

A horizontally mounted OS0-64 sees +-45 degrees about the horizon: directly above and below
the vehicle there are cones it never observes. A ceiling (or a canopy) is then only seen as a
ring at the cone's edge, the ring shrinks as the vehicle climbs, and each scan reveals points
nearer than the last, faster than the barrier can brake for: the adversarial forest scenario
flew through a canopy that way. So a horizontal surface seen near the edge of a blind cone is
taken as continuing across it: virtual obstacle points fill the cone's footprint directly
above (below) the vehicle at the surface's height. A few points would not do: the composite
barrier is a soft minimum, and a handful of points above weighs little against hundreds of
ground points the vehicle is climbing away from.

Both cones: below is the same problem mirrored. In the forest the adversary held the
vehicle over one spot and then drove it down into ground it only saw as a shrinking ring
(a collision with the filter on, upper cone only). Elevation is measured in the world frame
(the sensor is assumed mounted level, as the default extrinsics are).

Which voxels are such a surface: what sets an underside (a ceiling, a canopy, a slab, a
lintel) apart from a wall or a trunk at the cone's edge is what lies beneath it (above it,
for the lower cone's floors and table tops): a vertical surface continues in the voxels
directly below its edge voxel, which are in view; an underside has nothing there. So only an
edge voxel with no occupied voxel in the ``support_voxels`` layers beneath it (its own column
and the eight around it: a leaning trunk or a sloped wall steps a voxel sideways within two)
counts. Before, any voxel at the cone's edge counted once four of the eight sectors had one:
a wall the vehicle stood at eps from spans five, so every wall made a virtual ceiling and
floor about eps above and below the vehicle; squeezed between them and the wall, the QP went
infeasible and gave up collision sectors, the wall's among them, in 18% of the flying ticks
of the chaos flight at a wall on PX4 SITL (21 ticks of 3,557 since).

Per sector, at its own height: each of the eight azimuth sectors whose edge voxels hold such
a surface fills its wedge of the footprint disc (radius height / tan(half FOV), at most
``max_radius_m``) at the height of its nearest one, and the footprint's centre, directly
above the vehicle, at the nearest of all. A surface seen on one side only may still reach
over the vehicle, and an edge just beside the vertical path is seen only once the vehicle is
level with it: climbing at 1.5 m/s past the edge of a 4 m canopy box 0.6 m to the side came
to 0.36 m (campaign world 618) when a fill needed four sectors. No climb-rate bound can do
the same: a point a distance rho beside the vertical path is first seen at a gap of
rho tan(90 deg - half FOV), rho sqrt(2) away at 45 degrees, so for rho near
(eps + hull) / sqrt(2) no braking distance is left at any speed. Conservative on purpose: a
lamp or a beam beside the vehicle stops a climb beneath it until the vehicle moves aside.

Once ``min_sectors`` sectors hold one, the surface is taken to surround the cone and the
sectors that see none are filled too, at the height by which that many do: under a 1.8 m
canopy box, 0.3 m off its centre, the sectors towards the near edge see nothing (the
underside there is inside the cone) and, left open, the barrier steered a 2.4 m/s climb
round that edge at 0.45 m (world 999; with any edge voxel counted, as before, it collided).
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


def _beneath_offsets(side: int, depth_voxels: int) -> np.ndarray:
    """Key offsets of the 3 x 3 columns ``depth_voxels`` deep towards the vehicle's level:
    down (NED +z) beneath an underside (``side`` +1), up above a floor (-1)."""
    return np.array(
        [
            voxel_key_offset(di, dj, side * dk)
            for di in (-1, 0, 1)
            for dj in (-1, 0, 1)
            for dk in range(1, depth_voxels + 1)
        ],
        dtype=np.int64,
    )


def _contains(sorted_keys: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Which ``queries`` are in ``sorted_keys`` (np.isin, without sorting both each call)."""
    at = np.minimum(np.searchsorted(sorted_keys, queries), sorted_keys.size - 1)
    return sorted_keys[at] == queries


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

    A surface is an occupied voxel within ``margin_rad`` of a cone's edge with nothing in
    the ``support_voxels`` layers beneath it (``spacing_m``: the map's voxel); each sector
    holding one is filled at voxel spacing across its wedge of the disc the cone cuts at the
    nearest one's height, so that it weighs in the composite barrier as a ceiling the sensor
    had seen would; once ``min_sectors`` sectors hold one, the sectors holding none are
    filled too, at the height by which that many do. ``support_voxels`` 0 takes every edge
    voxel as a surface.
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
    sorted_keys = np.sort(keys) if keys is not None else None
    patches = []
    for name, side in (("above", 1), ("below", -1)):
        if name not in sides:
            continue
        edge = np.flatnonzero(at_edge & (side * up > 0))
        if edge.size and support_voxels > 0:
            beneath = keys[edge][:, None] + _beneath_offsets(side, support_voxels)[None, :]
            edge = edge[~_contains(sorted_keys, beneath).any(axis=1)]
        if edge.size == 0:
            continue
        height_per_sector = np.full(sectors, np.inf)
        np.minimum.at(height_per_sector, sector[edge], np.abs(up[edge]))
        seen = np.sort(height_per_sector[np.isfinite(height_per_sector)])
        if seen.size >= min_sectors:  # around the cone: the sectors that see none too
            height_per_sector = np.minimum(height_per_sector, seen[min_sectors - 1])
        height_per_sector[~np.isfinite(height_per_sector)] = np.nan
        radius_per_sector = np.clip(
            height_per_sector / math.tan(half_fov_rad), spacing_m, max_radius_m
        )
        offsets = _disc_offsets(float(np.nanmax(radius_per_sector)), spacing_m)
        r = np.hypot(offsets[:, 0], offsets[:, 1])
        of = _sector_of(offsets[:, 0], offsets[:, 1], sectors)
        height = height_per_sector[of]
        centre = r <= spacing_m + 1e-9  # directly above: whichever sector is nearest
        height[centre] = np.nanmin(height_per_sector)
        keep = ((r <= radius_per_sector[of] + 1e-9) | centre) & np.isfinite(height)
        patches.append(
            np.column_stack(
                (
                    position_ned[0] + offsets[keep, 0],
                    position_ned[1] + offsets[keep, 1],
                    position_ned[2] - side * height[keep],
                )
            )
        )
    return np.vstack(patches) if patches else np.empty((0, 3))
