"""The benchmark of getting in the way: a planned path keeps its clearance, a pilot follows it
to its end, and the campaign's table says how much the filter changed and slowed."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from companion.sim.operators import ScriptedOperator
from companion.sim.path_follower import PathFollower
from companion.sim.path_table import summarise_paths
from companion.sim.planner import NoPathError, path_scenario, plan_path
from companion.sim.scenario import OperatorSpec, load_scenario, seen_from_start
from companion.sim.scene import Scene
from companion.sim.worlds import generate_world


def _sampled_clearance(scene: Scene, waypoints: np.ndarray) -> float:
    samples = np.concatenate(
        [a + np.linspace(0, 1, 200)[:, None] * (b - a) for a, b in itertools.pairwise(waypoints)]
    )
    return float(scene.clearance(samples).min())


def test_the_tunnel_path_runs_along_its_axis_to_the_dead_end() -> None:
    tunnel = load_scenario("tunnel")
    scene = Scene(tunnel.scene, threads=1)
    path = plan_path(scene, tunnel.start.north_east_m, tunnel.altitude_m, 0.9)
    assert len(path.waypoints_ned) == 2  # straight: nothing to go round
    assert np.allclose(path.waypoints_ned[:, 1:], [[0.0, -1.1]] * 2, atol=1e-6)
    # The dead end's face is at x = 12.02: the path ends 0.9 m before it (one cell).
    assert 10.9 <= path.waypoints_ned[-1, 0] <= 11.13
    assert _sampled_clearance(scene, path.waypoints_ned) >= 0.9 - 0.011
    with pytest.raises(NoPathError, match="ceiling"):
        plan_path(scene, tunnel.start.north_east_m, tunnel.altitude_m, 1.2)


@pytest.mark.parametrize("seed", [1, 4, 6])
def test_a_world_path_keeps_its_clearance_everywhere(seed: int) -> None:
    world = generate_world(seed)
    scene = Scene(world.scene, threads=1)
    path = plan_path(scene, world.start.north_east_m, world.altitude_m, 1.0, max_length_m=30.0)
    assert 2.0 <= path.length_m <= 30.0 + 1.0
    assert _sampled_clearance(scene, path.waypoints_ned) >= 1.0 - 0.011
    assert path.min_clearance_m >= 1.0 - 0.011
    assert np.all(path.waypoints_ned[:, 2] == -path.altitude_m)
    assert path.altitude_m >= 1.0  # the floor kept at the clearance too


def test_the_start_moves_to_the_nearest_point_with_the_clearance() -> None:
    pillar = [
        {"type": "plane", "z": 0.0, "size": 40},
        {"type": "cylinder", "center": [1.0, 0.0, -2.0], "radius": 0.2, "height": 4.0},
        {"type": "box", "center": [8.0, 0.0, -2.0], "size": [0.2, 4.0, 4.0]},
    ]
    scene = Scene(pillar, threads=1)
    path = plan_path(scene, (0.0, 0.0), 1.5, 1.0)
    start = path.waypoints_ned[0]
    assert float(scene.clearance(start)[0]) >= 1.0 - 0.011
    assert np.hypot(*start[:2]) < 0.5  # 0.8 m from the pillar's surface: moved 0.2-0.4 m
    with pytest.raises(NoPathError, match="within"):
        plan_path(scene, (0.0, 0.0), 1.5, 1.0, max_start_shift_m=0.1)


def test_the_follower_slows_for_corners_and_stops_at_the_goal() -> None:
    corner = np.array([[0.0, 0.0, -1.5], [12.0, 0.0, -1.5], [12.0, 12.0, -1.5]])
    follower = PathFollower(corner, 3.0)
    at_corner = follower.speed[int(np.argmin(np.abs(follower.s - 12.0)))]
    assert at_corner < 0.5  # a 90 deg corner: 0.05 m deviation at 1.5 m/s^2
    assert follower.speed.max() == pytest.approx(3.0)  # reached on the straights
    # A vehicle that flies every command exactly (20 Hz) gets there, near the path.
    p, t, worst = corner[0].copy(), 0.0, 0.0
    while follower.reached_s is None and t < 60.0:
        p = p + 0.05 * follower.command(t, p)
        t += 0.05
        worst = max(
            worst, min(abs(p[1]) if p[0] < 12.0 else 0.0, abs(p[0] - 12.0) if p[1] > 0 else 9)
        )
    assert follower.reached_s is not None
    assert follower.reached_s == pytest.approx(follower.planned_time_s, rel=0.15)
    assert worst < 0.15  # the corner is cut by less than the pursuit's lookahead
    assert np.all(follower.command(t + 1.0, p) == 0.0)  # held at the goal


def test_a_path_operator_needs_waypoints_and_turns_with_the_start() -> None:
    with pytest.raises(ValueError, match="path_ned_m"):
        OperatorSpec(type="path")
    tunnel = path_scenario(load_scenario("tunnel"), 0.9, 1.5)
    moved = tunnel.with_changes(start=tunnel.start.model_copy(update={"yaw_deg": 90.0}))
    seen = seen_from_start(moved)
    # 11 m north in the scene is 11 m to the left (west) of a start facing east.
    first, last = np.array(seen.operator.path_ned_m[0]), np.array(seen.operator.path_ned_m[-1])
    assert np.allclose(first, [0.0, 0.0, -1.1], atol=1e-6)
    assert last[1] == pytest.approx(-path_length(tunnel), abs=1e-6)
    operator = ScriptedOperator(tunnel.operator, Scene(tunnel.scene, threads=1))
    assert operator.path_report()["reached_goal"] is False


def path_length(scenario) -> float:
    w = np.array(scenario.operator.path_ned_m)
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())


def test_the_path_table_compares_each_run_with_its_twin() -> None:
    def run(draw, filt, changed, time_s, closest, relaxed=0, kind="room"):
        path = {"reached_goal": True, "time_to_goal_s": time_s, "time_share": 10.0 / time_s}
        return {"scenario": kind, "filter": filt, "draw": draw, "path": path,
                "intervention_share": changed, "min_distance_m": closest, "verdict": "pass",
                "collision_relaxed_ticks": relaxed, "relaxed_ticks": relaxed}  # fmt: skip

    results = [
        run(0, True, 0.02, 12.5, 0.95), run(0, False, 0.0, 10.0, 0.9),
        run(1, True, 0.10, 10.0, 0.99, relaxed=3), run(1, False, 0.0, 10.0, 0.97),
        run(2, True, 0.5, 20.0, 0.6, kind="tunnel"), run(2, False, 0.0, 11.0, 0.8, kind="tunnel"),
    ]  # fmt: skip
    rows = {r["scenario"]: r for r in summarise_paths(results)}
    assert set(rows) == {"room", "tunnel", "all"}
    room = rows["room"]
    assert room["runs"] == 2
    assert room["reached_goal"] == 2
    assert room["speed_vs_twin_p50"] == pytest.approx((0.8 + 1.0) / 2)
    assert room["ticks_changed_p50"] == pytest.approx(0.06)
    assert room["closest_m"] == 0.95
    assert room["twin_closest_m"] == 0.9
    assert room["collision_relaxed_ticks"] == 3
    assert rows["all"]["runs"] == 3
    assert rows["tunnel"]["speed_vs_twin_p50"] == pytest.approx(0.55)
    assert summarise_paths([r for r in results if "path" not in r]) == []


def _cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", *args],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def test_a_path_that_cannot_be_planned_is_refused_with_the_reason(tmp_path) -> None:
    proc = _cli("sim", "tunnel", "--fast", "--operator", "path", "--clearance-m", "1.2",
                "--out", str(tmp_path))  # fmt: skip
    assert proc.returncode == 2
    assert "no path at 1.2 m" in proc.stderr
    assert "ceiling" in proc.stderr


@pytest.mark.flight
def test_the_tunnel_path_is_flown_to_its_end_and_reported(tmp_path) -> None:
    """A campaign of one named scenario with a path operator: one draw, flown with the filter
    and without, to the goal; the path table says how much the filter changed and slowed."""
    out = tmp_path / "campaign"
    proc = _cli("campaign", "tunnel", "--operator", "path", "--clearance-m", "0.9", "--fast",
                "--jobs", "2", "--lidar", "32x512", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "getting in the way" in proc.stdout
    result = json.loads((out / "campaign.json").read_text())
    assert len(result["runs"]) == 2  # one draw, as it is: its path is planned for its start
    for run in result["runs"]:
        assert run["path"]["reached_goal"], run
        assert run["verdict"] == "pass"  # ended at the goal, not void for it
        assert run["flown_s"] < run["path"]["time_to_goal_s"] + 1.5
    (row,) = result["path_table"]
    assert row["runs"] == 1
    assert row["twin_closest_m"] > 0.85  # the pilot keeps the tunnel's axis
    assert 0.0 < row["speed_vs_twin_p50"] <= 1.05
    assert row["collision_relaxed_ticks"] == 0
