"""The immutable obstacle set handed from the map to the control loop.

An :class:`ObstacleSet` is built once per map update (10 Hz) and evaluated at every control
tick (100 Hz), so everything that depends on the points alone is prepared here: the rows of
``[xi; |xi|^2; 1]`` with ``xi = x_i - c`` relative to the set's centroid ``c``. With them all
of ``nu0, nu1, nu2`` of (13)-(14) become one small matrix product per tick (see ``cbf.py``);
centring keeps ``|d|^2 = |xi|^2 - 2 xi.(x - c) + |x - c|^2`` free of cancellation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Farther than this from the NED origin is a corrupted point, not an obstacle; beyond it the
# squared distances of (13) would lose all precision (and overflow near 1e154).
MAX_ABS_COORDINATE_M = 1.0e6


class ObstacleShapeError(ValueError):
    """The obstacle array does not have shape (N, 3) or is not numeric."""


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Obstacle points ``x_i`` in NED [m] (finite rows only), read-only.

    ``dropped_non_finite`` counts rows of the input that held NaN or inf and were discarded,
    ``dropped_out_of_range`` rows with a coordinate beyond ``MAX_ABS_COORDINATE_M``.
    ``stamp_s`` is the time of the data the set was built from (caller's clock; the core
    never reads a clock).
    """

    points_ned: np.ndarray
    center_ned: np.ndarray
    augmented_rows: np.ndarray
    dropped_non_finite: int
    dropped_out_of_range: int
    stamp_s: float

    @property
    def count(self) -> int:
        return int(self.points_ned.shape[0])

    @classmethod
    def from_points(cls, points_ned: object, stamp_s: float = 0.0) -> ObstacleSet:
        """Validate and prepare an (N, 3) array of NED points; N may be 0."""
        try:
            arr = np.asarray(points_ned, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ObstacleShapeError(f"obstacles are not numeric: {exc}") from None
        if arr.size == 0:
            arr = np.empty((0, 3))
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ObstacleShapeError(f"obstacles must have shape (N, 3), got {arr.shape}")
        # Work on the (3, N) transpose: numpy is several times faster on long contiguous rows
        # than on (N, 3) broadcasting.
        columns = np.ascontiguousarray(arr.T)
        finite = np.isfinite(columns).all(axis=0)
        n_finite = int(np.count_nonzero(finite))
        with np.errstate(invalid="ignore"):
            keep = finite & (np.abs(columns) <= MAX_ABS_COORDINATE_M).all(axis=0)
        n = int(np.count_nonzero(keep))
        if n != arr.shape[0]:
            columns = np.ascontiguousarray(columns[:, keep])
        rows = np.empty((5, n))
        center = columns.mean(axis=1) if n else np.zeros(3)
        np.subtract(columns, center[:, None], out=rows[0:3])
        np.einsum("ij,ij->j", rows[0:3], rows[0:3], out=rows[3])
        rows[4] = 1.0
        points = columns.T
        for a in (points, center, rows):
            a.setflags(write=False)
        return cls(points, center, rows, arr.shape[0] - n_finite, n_finite - n, float(stamp_s))

    @classmethod
    def empty(cls, stamp_s: float = 0.0) -> ObstacleSet:
        return cls.from_points(np.empty((0, 3)), stamp_s)
