from __future__ import annotations

import math

import numpy as np
import pytest

from companion.mapping.blind_cone import blind_cone_points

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


def test_a_surrounding_ceiling_sets_the_height_not_one_lower_voxel_beside_it() -> None:
    lamp = np.array([[0.9, 0.0, HERE[2] - 0.9]])  # one low voxel at the edge, on one side
    virtual = blind_cone_points(np.vstack((_ring(1.5, 1.6), lamp)), HERE, HALF_FOV)
    assert virtual[:, 2] == pytest.approx(HERE[2] - 1.5)


def test_half_a_ring_is_still_a_surface() -> None:
    ring = _ring(1.5, 1.6)
    half = ring[ring[:, 0] > 0]  # a canopy's edge seen on one half only
    virtual = blind_cone_points(half, HERE, HALF_FOV)
    assert virtual.shape[0] > 100
