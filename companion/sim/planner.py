"""A planner's path through a scene that keeps a chosen clearance from every surface.

For the benchmark of getting in the way (``docs/experiments.md``, "Getting in the way"): an
operator who is not trying to crash follows a collision-free path, and the filter should then
leave it alone. The path is planned at one altitude (a slice of the scene: the floor, a ceiling
and every object count, through the slice's 3D distance to them):

1. the slice is a grid of ``cell_m`` cells around the start; a cell is free when its centre
   is at least ``clearance_m`` from every surface (``Scene.clearance``, so inside an object is
   never free);
2. Dijkstra over the free cells connected to the start (8 neighbours), with SciPy's
   ``csgraph``; the goal is the free cell farthest along the graph from the start inside the
   scene's objects' extent (a corridor's dead end, the far side of a forest), or nearer when
   that is longer than ``max_length_m``;
3. the cell path is shortened by string pulling: from each kept waypoint, the farthest later
   cell whose straight segment keeps ``clearance_m`` (the scene sampled every 5 cm).

The altitude: the scenario's, raised to ``clearance_m`` above the floor and lowered to
``clearance_m`` below a ceiling over the start; no altitude keeps both (a 2.2 m corridor at
clearance 1.5 m) and there is no path (:class:`NoPathError`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .path_follower import PathFollower
from .scenario import OperatorSpec, Scenario, ScenarioError
from .scene import Plane, Scene

# A point this much inside the clearance still keeps it: Open3D's distances are float32 and a
# path along a tunnel's axis is exactly at its clearance.
CLEARANCE_TOLERANCE_M = 0.01
SEGMENT_STEP_M = 0.05


class NoPathError(ScenarioError):
    """No path of the asked clearance from the start (or no altitude that keeps it)."""


@dataclass(frozen=True)
class PlannedPath:
    waypoints_ned: np.ndarray  # (K, 3), the first at the start
    clearance_m: float  # asked
    min_clearance_m: float  # kept, along the segments as sampled
    altitude_m: float

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.waypoints_ned, axis=0), axis=1).sum())


def flight_altitude(scene: Scene, start_ne: tuple[float, float], altitude_m: float,
                    clearance_m: float) -> float:  # fmt: skip
    """``altitude_m`` moved to keep ``clearance_m`` from the floor and any ceiling over the
    start (a ray up from the floor finds it)."""
    margin = clearance_m + CLEARANCE_TOLERANCE_M
    up = scene.cast(np.array([[start_ne[0], start_ne[1], -0.05]]), np.array([[0.0, 0.0, -1.0]]))
    ceiling = float(up[0]) + 0.05
    low, high = margin, ceiling - margin
    if low > high:
        raise NoPathError(
            f"a ceiling {ceiling:.2f} m up leaves no altitude {clearance_m} m from both"
        )
    return float(min(max(altitude_m, low), high))


def objects_extent(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The north-east box of the scene's objects other than planes (the ground, ceilings)."""
    boxes = [
        mesh.get_axis_aligned_bounding_box()
        for obj, mesh in zip(scene.objects, scene.meshes, strict=True)
        if not isinstance(obj, Plane)
    ]
    if not boxes:
        raise NoPathError("nothing in the scene but planes: no extent to plan a path across")
    low = np.min([b.get_min_bound()[:2] for b in boxes], axis=0)
    high = np.max([b.get_max_bound()[:2] for b in boxes], axis=0)
    return low, high


def plan_path(
    scene: Scene,
    start_ne: tuple[float, float],
    altitude_m: float,
    clearance_m: float,
    max_length_m: float = math.inf,
    cell_m: float = 0.2,
    max_start_shift_m: float = 3.0,
) -> PlannedPath:
    """The path of the module's docstring from above ``start_ne``, or from the nearest point
    within ``max_start_shift_m`` that keeps the clearance (the path's first waypoint says
    where); raises :class:`NoPathError`."""
    altitude = flight_altitude(scene, start_ne, altitude_m, clearance_m)
    low, high = objects_extent(scene)
    start = np.array([start_ne[0], start_ne[1]])
    # The grid: centred on the start (a path along an axis through it lies on a grid line),
    # over the objects' extent and the start, one clearance beyond.
    reach_low = np.minimum(low, start) - clearance_m - cell_m
    reach_high = np.maximum(high, start) + clearance_m + cell_m
    n_low = np.ceil((start - reach_low) / cell_m).astype(int)
    n_high = np.ceil((reach_high - start) / cell_m).astype(int)
    north = start[0] + cell_m * np.arange(-n_low[0], n_high[0] + 1)
    east = start[1] + cell_m * np.arange(-n_low[1], n_high[1] + 1)
    grid_n, grid_e = np.meshgrid(north, east, indexing="ij")
    centres = np.column_stack((grid_n.ravel(), grid_e.ravel(), np.full(grid_n.size, -altitude)))
    need = clearance_m - CLEARANCE_TOLERANCE_M
    free = (scene.clearance(centres) >= need).reshape(grid_n.shape)
    start_cell = (int(n_low[0]), int(n_low[1]))
    if not free[start_cell]:
        # A generated world's start is anywhere clear of eps: begin at the nearest free cell.
        rows, cols = np.nonzero(free)
        gaps = np.hypot(rows - start_cell[0], cols - start_cell[1]) * cell_m
        if gaps.size == 0 or gaps.min() > max_start_shift_m:
            raise NoPathError(
                f"no point within {max_start_shift_m} m of the start is {clearance_m} m from "
                f"every surface at {altitude:.2f} m"
            )
        k = int(np.argmin(gaps))
        start_cell = (int(rows[k]), int(cols[k]))
        start = centres[np.ravel_multi_index(start_cell, free.shape), :2]
    distance, predecessors = _shortest_paths(free, start_cell, cell_m)
    inside = (grid_n >= low[0]) & (grid_n <= high[0]) & (grid_e >= low[1]) & (grid_e <= high[1])
    reachable = np.isfinite(distance) & inside.ravel() & (distance <= max_length_m)
    if not reachable.any() or distance[reachable].max() < 2.0:
        raise NoPathError(f"no free cell 2 m along from the start at clearance {clearance_m} m")
    goal = int(np.flatnonzero(reachable)[np.argmax(distance[reachable])])
    cells = [goal]
    while cells[-1] != np.ravel_multi_index(start_cell, free.shape):
        cells.append(int(predecessors[cells[-1]]))
    cells.reverse()
    points = centres[cells]
    points[0] = (start[0], start[1], -altitude)
    waypoints = _string_pulled(scene, points, need)
    return PlannedPath(waypoints, clearance_m, _segments_clearance(scene, waypoints), altitude)


def _shortest_paths(free: np.ndarray, start: tuple[int, int], cell_m: float):
    """Dijkstra from ``start`` over the 8-connected free cells: (distance, predecessor) per
    cell of the flattened grid (inf and -9999 for the cells it does not reach)."""
    rows, cols = free.shape
    index = np.arange(free.size).reshape(free.shape)
    heads, tails, lengths = [], [], []
    for dn, de in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r_lo, r_hi = max(0, -dn), rows - max(0, dn)
        c_lo, c_hi = max(0, -de), cols - max(0, de)
        both = free[r_lo:r_hi, c_lo:c_hi] & free[r_lo + dn : r_hi + dn, c_lo + de : c_hi + de]
        heads.append(index[r_lo:r_hi, c_lo:c_hi][both])
        tails.append(index[r_lo + dn : r_hi + dn, c_lo + de : c_hi + de][both])
        lengths.append(np.full(heads[-1].size, cell_m * math.hypot(dn, de)))
    graph = sp.coo_matrix(
        (np.concatenate(lengths), (np.concatenate(heads), np.concatenate(tails))),
        shape=(free.size, free.size),
    ).tocsr()
    source = int(np.ravel_multi_index(start, free.shape))
    return dijkstra(graph, directed=False, indices=source, return_predecessors=True)


def _segment_samples(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / SEGMENT_STEP_M) + 1)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _segments_clearance(scene: Scene, waypoints: np.ndarray) -> float:
    samples = np.concatenate([_segment_samples(a, b) for a, b in itertools.pairwise(waypoints)])
    return float(scene.clearance(samples).min())


def _string_pulled(scene: Scene, points: np.ndarray, need_m: float) -> np.ndarray:
    """From each kept point, the farthest later point in line of sight at ``need_m``
    (found by bisection over the later points, then stepped back to one that holds)."""
    kept = [0]
    i, last = 0, len(points) - 1
    while i < last:
        j = last
        while j > i + 1:
            if scene.clearance(_segment_samples(points[i], points[j])).min() >= need_m:
                break
            # Far points fail most: halve the jump until one holds.
            j = i + 1 + (j - i - 1) // 2 if j - i > 8 else j - 1
        kept.append(j)
        i = j
    return points[kept]


def path_scenario(
    scenario: Scenario, clearance_m: float, speed_m_s: float, max_length_m: float = 30.0
) -> Scenario:
    """``scenario`` flown by a path operator instead of its own: a path planned at
    ``clearance_m`` from its start (moved as :func:`plan_path` says), at up to ``speed_m_s``,
    with time for it (twice the path's planned time and 10 s; the run ends at the goal) and
    the app's teleop speed cap raised to it. The scene, wind and vehicle are the scenario's.
    Raises :class:`NoPathError` (a :class:`ScenarioError`) naming the scenario."""
    scene = Scene(scenario.scene, threads=1)
    try:
        path = plan_path(scene, scenario.start.north_east_m, scenario.altitude_m, clearance_m,
                         max_length_m)  # fmt: skip
    except NoPathError as exc:
        raise NoPathError(f"{scenario.name}: no path at {clearance_m:g} m: {exc}") from None
    planned_s = PathFollower(path.waypoints_ned, speed_m_s).planned_time_s
    operator = OperatorSpec(
        type="path",
        speed_m_s=speed_m_s,
        path_ned_m=tuple(tuple(float(v) for v in p) for p in path.waypoints_ned),
        path_clearance_m=clearance_m,
    )
    app = {section: dict(values) for section, values in scenario.app.items()}
    teleop_cap = app.get("operator", {}).get("max_speed_m_s", 0.0)
    app.setdefault("operator", {})["max_speed_m_s"] = max(teleop_cap, speed_m_s)
    start = path.waypoints_ned[0]
    return scenario.with_changes(
        description=f"{scenario.description}; a path at {clearance_m:g} m, {speed_m_s:g} m/s",
        operator=operator,
        start=scenario.start.model_copy(update={"north_east_m": (float(start[0]),
                                                                 float(start[1]))}),
        altitude_m=path.altitude_m,
        duration_s=min(3600.0, 2.0 * planned_s + 10.0),
        app=app,
    )  # fmt: skip
