"""Generated worlds: seeded, valid, off the grid, clear starts; a campaign over them writes
every draw, and any draw re-flies alone."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from companion.sim.campaign import load_draw
from companion.sim.scenario import ScenarioError, start_point_ned
from companion.sim.scene import Scene, parse_objects
from companion.sim.worlds import KINDS, WorldParams, generate_world, world_seeds


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_is_seeded_valid_and_starts_clear(kind) -> None:
    a, b = generate_world(5, kind=kind), generate_world(5, kind=kind)
    assert a == b  # a draw is its seed
    assert a != generate_world(6, kind=kind)
    parse_objects(a.scene)  # every object checks as a scenario file's would
    scene = Scene(a.scene, threads=1)
    assert scene.clearance(start_point_ned(a))[0] >= WorldParams().start_clearance_m
    assert a.app["operator"]["max_speed_m_s"] == 3.0
    assert 0.7 * 2.58 <= a.truth.mass_kg <= 1.4 * 2.58
    assert 0.4 <= a.truth.hover_throttle <= 0.6


def test_worlds_are_not_aligned_to_the_voxel_grid() -> None:
    """Boxes are turned by arbitrary yaws and nothing sits on a 0.2 m grid line."""
    yaws, offsets = [], []
    for seed in range(20):
        for obj in generate_world(seed).scene:
            if obj["type"] == "box":
                yaws.append(obj["yaw_deg"] % 90.0)
                offsets.append(np.asarray(obj["center"][:2]) % 0.2)
    assert np.std(yaws) > 10.0
    assert np.ptp(np.concatenate(offsets)) > 0.15


def test_the_kinds_all_occur_and_the_seeds_differ_by_campaign() -> None:
    kinds = {generate_world(s).description.split()[1] for s in world_seeds(0, 40)}
    assert kinds == set(KINDS)
    assert not set(world_seeds(0, 10)) & set(world_seeds(1, 10))


OPEN = ("forest", "poles")


def test_a_constant_operator_in_the_open_flies_at_something_it_reaches() -> None:
    """In forests and among poles a heading drawn at random flew clear (8 of 100 twins were
    not dangerous): a constant operator there is aimed at an object within 60% of the flight."""
    aimed = 0
    for seed in range(2_000_000, 2_000_200):
        world = generate_world(seed)
        if world.operator.type != "constant" or world.name.split("-")[0] not in OPEN:
            continue
        v = np.asarray(world.operator.velocity_ned_m_s, dtype=float)
        speed = float(np.linalg.norm(v))
        start = start_point_ned(world)
        hit = Scene(world.scene, threads=1).cast(start[None, :], (v / speed)[None, :])[0]
        assert hit <= 0.6 * speed * world.duration_s + 0.5, (seed, hit)
        aimed += 1
    assert aimed > 10


@pytest.mark.flight
def test_a_world_campaign_writes_every_draw_and_one_re_flies_alone(tmp_path) -> None:
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "companion.cli", "campaign", "--worlds", "random", "--runs", "2",
           "--fast", "--duration-s", "4", "--lidar", "32x512", "--out", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    data = json.loads((out / "campaign.json").read_text())
    assert len(data["draws"]) == 2
    assert len(data["runs"]) == 4  # each draw with the filter and without
    assert {r["scenario"] for r in data["runs"]} <= set(KINDS)  # grouped by kind
    assert all(r["draw"] in (0, 1) for r in data["runs"])
    assert "dangerous" in data["table"][0]
    # Run again: refused without --resume; with it, nothing flies again and the table stands.
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr
    assert "--resume" in proc.stderr
    proc = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    resumed = json.loads((out / "campaign.json").read_text())
    assert resumed["throughput"]["resumed_runs"] == 4
    assert resumed["throughput"]["runs"] == 0
    assert resumed["table"] == data["table"]
    again = load_draw(f"{out / 'campaign.json'}:1")
    assert again.model_dump(mode="json") == data["draws"][1]
    with pytest.raises(ScenarioError, match="draws 0-1"):
        load_draw(f"{out / 'campaign.json'}:7")
    proc = subprocess.run(
        [sys.executable, "-m", "companion.cli", "sim", "--draw", f"{out / 'campaign.json'}:0",
         "--fast", "--no-figures", "--out", str(tmp_path / "again")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert "verdict" in proc.stdout, proc.stderr
    assert (tmp_path / "again" / "summary.json").is_file()
