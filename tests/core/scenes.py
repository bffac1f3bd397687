"""Obstacle point sets (NED, 0.2 m spacing like the voxel map) for the closed-loop tests."""

from __future__ import annotations

import numpy as np

SPACING = 0.2


def _grid(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    A, B = np.meshgrid(a, b)
    return A.ravel(), B.ravel()


def wall_north(x_m: float, half_width_m: float = 3.0, depth_m: float = 4.0) -> np.ndarray:
    """A vertical wall x = x_m, y in +-half_width, from the ground (z=0) up to -depth."""
    y, z = _grid(
        np.arange(-half_width_m, half_width_m + 1e-9, SPACING), np.arange(-depth_m, 1e-9, SPACING)
    )
    return np.column_stack((np.full(y.size, x_m), y, z))


def wall_east(y_m: float, x_max_m: float, depth_m: float = 4.0) -> np.ndarray:
    x, z = _grid(np.arange(-3.0, x_max_m + 1e-9, SPACING), np.arange(-depth_m, 1e-9, SPACING))
    return np.column_stack((x, np.full(x.size, y_m), z))


def pillar(x_m: float, y_m: float, radius_m: float = 0.25, depth_m: float = 4.0) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    z = np.arange(-depth_m, 1e-9, SPACING)
    A, Z = np.meshgrid(angles, z)
    return np.column_stack(
        (x_m + radius_m * np.cos(A.ravel()), y_m + radius_m * np.sin(A.ravel()), Z.ravel())
    )


def corner(at_m: float) -> np.ndarray:
    """Walls x = at (for y <= at) and y = at (for x <= at): the vehicle flies into the corner."""
    north = wall_north(at_m, half_width_m=3.0)
    north = north[north[:, 1] <= at_m]
    east = wall_east(at_m, at_m)
    y_extra = np.arange(3.0 + SPACING, at_m + 1e-9, SPACING)
    if y_extra.size:
        y, z = _grid(y_extra, np.arange(-4.0, 1e-9, SPACING))
        north = np.vstack((north, np.column_stack((np.full(y.size, at_m), y, z))))
    return np.vstack((north, east))


def horizontal_plane(z_m: float, half_size_m: float = 3.0) -> np.ndarray:
    x, y = _grid(
        np.arange(-half_size_m, half_size_m + 1e-9, SPACING),
        np.arange(-half_size_m, half_size_m + 1e-9, SPACING),
    )
    return np.column_stack((x, y, np.full(x.size, z_m)))
