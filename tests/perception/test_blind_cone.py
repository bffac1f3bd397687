from __future__ import annotations

import math

import numpy as np
import pytest

from companion.perception.blind_cone import blind_cone_points

HALF_FOV = math.radians(45.0)
HERE = np.array([0.0, 0.0, -2.0])


def _ring(height_up_m: float, radius_m: float) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    return np.column_stack(
        (radius_m * np.cos(a), radius_m * np.sin(a), np.full(a.size, HERE[2] - height_up_m))
    )


def test_a_ceiling_seen_only_at_the_cone_edge_is_assumed_above() -> None:
    virtual = blind_cone_points(_ring(1.5, 1.6), HERE, HALF_FOV)
    assert virtual[:, 2] == pytest.approx(HERE[2] - 1.5)  # directly above, at the ring's height
    # filling the footprint of the cone (radius 1.5 m at 45 degrees) at voxel spacing
    assert np.hypot(virtual[:, 0], virtual[:, 1]).max() == pytest.approx(1.5, abs=0.2)
    assert virtual.shape[0] == pytest.approx(np.pi * 1.5**2 / 0.04, rel=0.1)


def test_the_ground_below_too_and_the_nearest_height_wins() -> None:
    occupied = np.vstack((_ring(-2.0, 2.1), _ring(-1.2, 1.3)))  # two rings below
    assert blind_cone_points(occupied, HERE, HALF_FOV, sides=("above",)).shape == (0, 3)
    virtual = blind_cone_points(occupied, HERE, HALF_FOV)  # both cones by default
    assert virtual[:, 2] == pytest.approx(HERE[2] + 1.2)


def test_walls_in_view_add_nothing() -> None:
    wall = np.column_stack((np.full(10, 2.0), np.linspace(-2, 2, 10), np.full(10, -2.5)))
    assert blind_cone_points(wall, HERE, HALF_FOV).shape == (0, 3)
    assert blind_cone_points(np.empty((0, 3)), HERE, HALF_FOV).shape == (0, 3)


def test_a_pillar_at_the_cone_edge_is_not_a_floor_or_a_ceiling() -> None:
    # a column of voxels 1.2 m to the side, from 1.5 m below to 1.5 m above the vehicle
    heights = np.linspace(-1.5, 1.5, 16)
    pillar = np.column_stack((np.full(16, 1.2), np.zeros(16), HERE[2] - heights))
    assert blind_cone_points(pillar, HERE, HALF_FOV).shape == (0, 3)


def test_each_sector_at_its_own_height_a_lamp_lowers_only_its_own() -> None:
    lamp = np.array([[0.9, 0.1, HERE[2] - 0.9]])  # one low voxel at the edge, on one side
    virtual = blind_cone_points(np.vstack((_ring(1.5, 1.6), lamp)), HERE, HALF_FOV)
    ceiling = virtual[np.isclose(virtual[:, 2], HERE[2] - 1.5)]
    under_lamp = virtual[np.isclose(virtual[:, 2], HERE[2] - 0.9)]
    assert under_lamp.shape[0] + ceiling.shape[0] == virtual.shape[0]
    # the lamp may hang over the vehicle: its sector's wedge and the centre, directly above
    assert np.hypot(under_lamp[:, 0], under_lamp[:, 1]).min() < 1e-9
    lamp_side = np.hypot(under_lamp[:, 0], under_lamp[:, 1]) > 0.21
    assert (np.arctan2(under_lamp[lamp_side, 1], under_lamp[lamp_side, 0]) >= 0).all()
    assert (np.arctan2(under_lamp[lamp_side, 1], under_lamp[lamp_side, 0]) <= np.pi / 4).all()
    # the seven other sectors keep the ceiling, out to the cone's footprint there
    assert ceiling.shape[0] == pytest.approx(7 / 8 * np.pi * 1.5**2 / 0.04, rel=0.15)
    assert np.hypot(ceiling[:, 0], ceiling[:, 1]).max() == pytest.approx(1.5, abs=0.2)


def _slab(
    height_up_m: float, rho_min_m: float, rho_max_m: float, azimuth_rad: float, width_rad: float
):
    """An underside seen from below: voxels at one height, in one direction, nothing beneath."""
    pts = []
    for rho in np.arange(rho_min_m, rho_max_m, 0.2):
        for a in np.arange(azimuth_rad - width_rad / 2, azimuth_rad + width_rad / 2, 0.2 / rho):
            pts.append((rho * np.cos(a), rho * np.sin(a), HERE[2] - height_up_m))
    return np.array(pts)


def test_an_overhang_on_one_side_is_assumed_over_the_vehicle_in_its_sector() -> None:
    # worlds 618/999: a canopy box's underside seen on one side only, its near edge 0.6 m
    # beside the vertical path and hidden in the cone; climbing came to 0.36 m and 0 m
    seen = _slab(1.8, 1.8, 4.5, 0.3, 0.6)  # only what is in view: rho >= the gap
    virtual = blind_cone_points(seen, HERE, HALF_FOV)
    assert virtual.shape[0] > 0
    assert virtual[:, 2] == pytest.approx(HERE[2] - 1.8, abs=0.11)
    assert np.hypot(virtual[:, 0], virtual[:, 1]).min() < 0.1  # over the vehicle
    azimuth = np.arctan2(virtual[:, 1], virtual[:, 0])
    assert np.all(
        (azimuth > -0.1) & (azimuth < np.pi / 4 + 0.1)
        | (np.hypot(virtual[:, 0], virtual[:, 1]) < 0.21)
    )
    # a lower cone mirror: a table top seen from above, nothing on top of it
    top = _slab(-1.0, 1.0, 2.0, 2.0, 0.5)
    below = blind_cone_points(top, HERE, HALF_FOV)
    assert below[:, 2] == pytest.approx(HERE[2] + 1.0, abs=0.11)


def test_a_wall_or_a_trunk_at_the_cone_edge_is_no_overhang() -> None:
    # a wall 1.5 m to the north, 2 m wide, from the floor 2 m below to 4 m above: its voxels at the
    # cone's edge have the wall beneath them
    # (points at voxel centres: a map's surface points lie inside their voxels)
    ys, zs = np.meshgrid(np.arange(-0.9, 1.0, 0.2), np.arange(-3.9, 2.0, 0.2))
    wall = np.column_stack((np.full(ys.size, 1.5), ys.ravel(), HERE[2] + zs.ravel()))
    assert blind_cone_points(wall, HERE, HALF_FOV).shape == (0, 3)
    # leaning 15 degrees: a voxel sideways within two
    up = np.arange(-2.9, 3.0, 0.2)
    trunk = np.column_stack((0.9 + 0.27 * up, np.full(up.size, 0.5), HERE[2] - up))
    assert blind_cone_points(trunk, HERE, HALF_FOV).shape == (0, 3)


def test_half_a_ring_is_still_a_surface() -> None:
    ring = _ring(1.5, 1.6)
    half = ring[ring[:, 0] > 0]  # a canopy's edge seen on one half only
    virtual = blind_cone_points(half, HERE, HALF_FOV)
    assert virtual.shape[0] > 100
    # ... surrounding the cone: the half that sees none is filled too (world 999: left open,
    # the barrier steered a climb round the canopy's near edge at 0.45 m)
    assert np.count_nonzero(virtual[:, 0] < -0.5) > 30
    assert virtual[:, 2] == pytest.approx(HERE[2] - 1.5)


def test_a_wall_at_eps_makes_no_ceiling_and_no_floor_above_the_floor() -> None:
    # the chaos flight at a wall: standing 0.5 m from a wall 8 m wide and 3 m tall, every
    # sector but the back ones has wall voxels at the cone's edge; they made a virtual
    # ceiling and floor about 0.5 m above and below the vehicle, and the QP, squeezed,
    # gave up collision sectors
    here = np.array([0.1, 0.1, -1.3])
    ys, zs = np.meshgrid(np.arange(-3.9, 4.0, 0.2), np.arange(-2.9, 0.0, 0.2))
    wall = np.column_stack((np.full(ys.size, 0.7), ys.ravel(), zs.ravel()))
    xs, ys = np.meshgrid(np.arange(-3.9, 0.6, 0.2), np.arange(-3.9, 4.0, 0.2))
    floor = np.column_stack((xs.ravel(), ys.ravel(), np.full(xs.size, -0.1)))
    virtual = blind_cone_points(np.vstack((wall, floor)), here, HALF_FOV)
    assert virtual.shape[0] > 0  # the floor, below
    assert virtual[:, 2] == pytest.approx(-0.1)
