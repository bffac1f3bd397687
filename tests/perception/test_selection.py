"""The filter's set: the nearest surface in every direction, however much floor is nearer."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.perception.blind_cone import blind_cone_points
from companion.perception.selection import DirectionBins, barrier_range_m, select_per_direction
from companion.perception.voxel_map import VoxelMap, nearest_points
from companion.sim.scenario import load_scenario
from companion.sim.scene import Scene
from tests.perception.test_voxel_map import scan_into

MAX_SPEED_M_S = 3.0  # operator.max_speed_m_s at its highest tested value (issue 12)


def test_the_barrier_range_is_where_nu2_of_a_head_on_surface_reaches_zero() -> None:
    p0, p1, eps = -3.0, -2.0, 0.5
    for v in (0.5, 1.5, 3.0):
        r = barrier_range_m(v, p0, p1, eps)
        nu2 = p0 * p1 * r**2 + 2 * (p0 + p1) * v * r + 2 * v**2 - p0 * p1 * eps**2
        assert nu2 == pytest.approx(0.0, abs=1e-9)
        assert r > eps
    assert barrier_range_m(1.5, p0, p1, eps) == pytest.approx(2.28, abs=0.01)
    assert barrier_range_m(3.0, p0, p1, eps) == pytest.approx(4.37, abs=0.01)


def test_the_end_wall_of_a_corridor_with_floor_and_ceiling_enters_from_beyond_the_barrier_range():
    """The corner scenario's corridor (2.5 m wide, floor and ceiling 1.3 m away): flown down
    it, the end wall is in the set from farther than the barrier needs at 3 m/s, plus the
    0.2 s the map and the filter take; the 400 nearest voxels let it in only at ~1.4 m."""
    scenario = load_scenario("corner")
    scene = Scene(scenario.scene, threads=1)
    end_wall_x = 13.1
    need_m = barrier_range_m(MAX_SPEED_M_S, -3.0, -2.0, 0.5) + 0.2 * MAX_SPEED_M_S
    bins = DirectionBins()
    vmap = VoxelMap()
    first_seen = {"bins": None, "nearest": None}
    for x in np.arange(0.0, 11.0, 0.25):
        here = np.array([x, 0.0, -1.3])
        scan_into(vmap, scene, position=here)
        occupied = vmap.occupied_surface()
        occupied = np.vstack((occupied, blind_cone_points(occupied, here, np.radians(45.0))))
        for name, chosen in (
            ("bins", select_per_direction(occupied, here, 400, bins)),
            ("nearest", nearest_points(occupied, here, 400)),
        ):
            on_wall = np.abs(chosen[:, 0] - end_wall_x) < 0.05
            if first_seen[name] is None and on_wall.any():
                first_seen[name] = end_wall_x - x
    assert first_seen["bins"] is not None
    assert first_seen["bins"] >= need_m, first_seen
    assert first_seen["nearest"] is None or first_seen["nearest"] < need_m  # the old way


def _softmin_offset(points: np.ndarray, here: np.ndarray, gamma=40.0, kappa=20.0) -> float:
    """h1's distance below gamma s_min of (15) at a hover (v = a = 0: nu2 = p0 p1 nu0)."""
    s = np.tanh(6.0 * (np.sum((points - here) ** 2, axis=1) - 0.25) / gamma)
    return float((gamma / kappa) * np.log(np.sum(np.exp(-kappa * (s - s.min())))))


def test_over_a_floor_the_nearest_point_is_kept_and_kappa_sets_the_offset() -> None:
    """Hovering 1.3 m over a floor: the binned set keeps the nearest floor point, and sinks
    h1 by (gamma/kappa) ln N_eff no more than the 400 nearest voxels did. The offset is set
    by kappa (a floor covers the whole lower hemisphere, so binning removes only a tenth of
    it): about 6 at the paper's 20, under 2 at 50 (docs/design.md, "One kappa")."""
    vmap = VoxelMap()
    here = np.array([0.0, 0.0, -1.3])
    scan_into(vmap, Scene([{"type": "plane", "z": 0.0, "size": 40}]), position=here)
    occupied = vmap.occupied_surface()
    occupied = np.vstack((occupied, blind_cone_points(occupied, here, np.radians(45.0))))
    chosen = select_per_direction(occupied, here, 400, DirectionBins())
    nearest = nearest_points(occupied, here, 400)
    r = np.linalg.norm(chosen - here, axis=1)
    assert r.min() == pytest.approx(1.3, abs=0.03)  # the nearest floor point is kept
    offsets = {k: _softmin_offset(chosen, here, kappa=k) for k in (20.0, 50.0)}
    for kappa, offset in offsets.items():
        assert offset <= _softmin_offset(nearest, here, kappa=kappa)
    assert offsets[50.0] < 0.35 * offsets[20.0]


@settings(max_examples=60, deadline=None)
@given(
    st.integers(min_value=1, max_value=3),
    st.floats(min_value=2.0, max_value=45.0),
    st.integers(min_value=0, max_value=2**31 - 1),
)
def test_each_bins_nearest_are_chosen_and_the_overall_nearest_always(per_bin, bin_deg, seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(500, 3)) * rng.uniform(0.5, 10.0, size=(500, 1))
    here = rng.normal(size=3)
    bins = DirectionBins(bin_deg, per_bin)
    chosen = select_per_direction(points, here, 10_000, bins)
    rel = points - here
    r = np.linalg.norm(rel, axis=1)
    b = bins.bin_of(rel, r)
    expected = set()
    for k in np.unique(b):
        members = np.flatnonzero(b == k)
        expected |= {tuple(points[i]) for i in members[np.argsort(r[members])[:per_bin]]}
    assert {tuple(p) for p in chosen} == expected
    capped = select_per_direction(points, here, 5, bins)
    assert len(capped) == 5
    assert tuple(points[np.argmin(r)]) in {tuple(p) for p in capped}


def test_bins_are_about_square_and_cover_the_sphere() -> None:
    bins = DirectionBins(10.0)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(200_000, 3))
    b = bins.bin_of(d, np.linalg.norm(d, axis=1))
    counts = np.bincount(b, minlength=int(bins.sectors_per_band().sum()))
    assert (counts > 0).all()  # every bin is some direction
    # Equal-area to within the rounding of sectors per band (the polar caps are the coarsest).
    assert counts.max() / np.median(counts) < 2.0
    with pytest.raises(ValueError, match="bin_deg"):
        DirectionBins(0.1)
