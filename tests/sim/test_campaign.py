from __future__ import annotations

import numpy as np
import pytest

from companion.sim.campaign import (
    TWIN_LIDAR,
    Randomisation,
    format_table,
    format_worst,
    randomise,
    summarise_campaign,
    twin_of,
    worst_run,
)
from companion.sim.scenario import load_scenario
from companion.sim.scene import Scene


def test_draws_are_seeded_within_their_ranges_and_start_clear_of_obstacles() -> None:
    base = load_scenario("forest")
    r = Randomisation()
    a = [randomise(base, np.random.default_rng(3), r) for _ in range(2)]
    assert a[0] == a[1]  # same seed, same draw
    rng = np.random.default_rng(4)
    scene = Scene(base.scene, threads=1)
    for _ in range(10):
        s = randomise(base, rng, r)
        start = np.array([*s.start.north_east_m, -s.altitude_m])
        assert scene.distance(start)[0] >= r.min_start_clearance_m
        extra = np.subtract(s.wind_ned_m_s, base.wind_ned_m_s)  # around the scenario's own
        assert np.linalg.norm(extra) <= r.max_wind_m_s + 1e-9
        ratio = s.operator.speed_m_s / base.operator.speed_m_s
        assert r.speed_factor[0] <= ratio <= r.speed_factor[1]
        assert r.mass_factor[0] <= s.truth.mass_kg / base.truth.mass_kg <= r.mass_factor[1]


def test_the_table_counts_collisions_per_scenario_and_filter() -> None:
    results = [
        {"scenario": "wall", "filter": True, "collision": False, "min_distance_m": 0.9},
        {"scenario": "wall", "filter": True, "collision": False, "min_distance_m": 0.7},
        {"scenario": "wall", "filter": False, "collision": True, "min_distance_m": 0.01},
        {"scenario": "wall", "filter": False, "error": "RuntimeError: no autopilot"},
    ]
    rows = summarise_campaign(results)
    on, off = rows
    assert (on["runs"], on["collisions"], on["min_distance_m"]) == (2, 0, pytest.approx(0.7))
    assert on["median_min_distance_m"] == pytest.approx(0.8)
    assert (off["runs"], off["collisions"], off["failed_to_fly"]) == (2, 1, 1)
    text = format_table(rows)
    assert "OFF" in text
    assert "0.70" in text


def test_the_unfiltered_twin_differs_from_its_draw_only_in_the_lidar() -> None:
    drawn = randomise(load_scenario("forest"), np.random.default_rng(5), Randomisation())
    twin = twin_of(drawn)
    assert (twin.lidar.beams, twin.lidar.columns) == (TWIN_LIDAR["beams"], TWIN_LIDAR["columns"])
    assert twin.with_changes(lidar=drawn.lidar) == drawn


def test_the_worst_run_is_the_nearest_filtered_one_and_says_how_to_fly_it_again() -> None:
    results = [
        {
            "scenario": "room",
            "filter": True,
            "draw": 0,
            "run": "a",
            "verdict": "pass",
            "collision": False,
            "min_distance_m": 0.71,
            "speed_share": 0.4,
            "relaxed_ticks": 0,
        },
        {
            "scenario": "pole",
            "filter": True,
            "draw": 1,
            "run": "b",
            "verdict": "pass",
            "collision": False,
            "min_distance_m": 0.52,
            "speed_share": 0.25,
            "relaxed_ticks": 3,
        },
        {
            "scenario": "pole",
            "filter": False,
            "draw": 1,
            "run": "c",
            "verdict": "collision",
            "collision": True,
            "min_distance_m": 0.0,
        },
        {"scenario": "room", "filter": True, "draw": 2, "error": "RuntimeError: x"},
    ]
    worst = worst_run(results)
    assert (worst["draw"], worst["min_distance_m"]) == (1, 0.52)
    line = format_worst(worst, "out/campaign.json")
    assert "0.520 m" in line
    assert "25%" in line
    assert "companion sim --draw out/campaign.json:1 --fast" in line
    # The re-fly flies against what the campaign flew: PX4 SITL's worst against PX4 SITL.
    assert format_worst(worst, "c.json", "px4").endswith("--draw c.json:1 --autopilot px4")
    rows = summarise_campaign(results)
    assert rows[0]["median_speed_share"] == pytest.approx(0.25)


def test_a_fast_campaign_runs_on_a_dask_cluster_it_is_given(tmp_path) -> None:
    """``--scheduler``: the runs go to that cluster's workers (here a LocalCluster started by
    the test, on ports picked free) and come back as the local one's do."""
    import json
    import subprocess
    import sys

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, scheduler_port=0,
                      dashboard_address=":0") as cluster, Client(cluster) as client:  # fmt: skip
        out = tmp_path / "c"
        proc = subprocess.run(
            [sys.executable, "-m", "companion.cli", "campaign", "hallway", "--runs", "1",
             "--fast", "--duration-s", "5", "--lidar", "32x512", "--no-unfiltered",
             "--scheduler", cluster.scheduler_address, "--out", str(out)],
            capture_output=True, text=True, timeout=600,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stdout + proc.stderr
        runs = json.loads((out / "campaign.json").read_text())["runs"]
        assert len(runs) == 1
        assert runs[0]["simulated_s"] > 4.0
        # The cluster's own scheduler handed the run to its workers.
        prefixes = client.run_on_scheduler(
            lambda dask_scheduler: sorted(dask_scheduler.task_prefixes)
        )
        assert "fast_run" in prefixes  # the key of a _fast_run task


def test_a_stopped_campaign_resumes_without_flying_its_finished_runs_again(
    tmp_path, monkeypatch
) -> None:
    """``runs.jsonl`` holds each finished run at once; ``resume`` takes back those flown with
    the very same scenario, flies the rest, and refuses to overwrite without being asked."""
    from companion.sim import campaign
    from companion.sim.scenario import ScenarioError

    flown: list[str] = []

    def fake_run(scenario, path, filter_enabled, *args):
        flown.append(path.name)
        return {"collision": False, "min_distance_m": 1.0, "verdict": "pass", "flown_s": 2.0}

    monkeypatch.setattr(campaign, "run_scenario", fake_run)
    base = load_scenario("hallway")
    out = tmp_path / "c"
    first = campaign.run_campaign([base], 3, out, seed=7, unfiltered=False)
    assert len(flown) == 3
    assert first["throughput"]["runs"] == 3
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 3
    # Killed while the last run's line was written: that run is flown again, no other.
    (out / "runs.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:25])
    with pytest.raises(ScenarioError, match="--resume"):
        campaign.run_campaign([base], 3, out, seed=7, unfiltered=False)
    flown.clear()
    again = campaign.run_campaign([base], 3, out, seed=7, unfiltered=False, resume=True)
    assert flown == ["hallway-002-filter"]
    assert again["throughput"]["resumed_runs"] == 2
    assert again["throughput"]["runs"] == 1
    assert [r["draw"] for r in again["runs"]] == [0, 1, 2]
    assert again["draws"] == first["draws"]

    # Nothing left to fly: no pool, no cluster is started for it.
    def no_pool(*args, **kwargs):
        raise AssertionError("a pool was started with nothing to fly")

    monkeypatch.setattr(campaign, "ThreadPoolExecutor", no_pool)
    monkeypatch.setattr(campaign, "dask_executor", no_pool)
    done = campaign.run_campaign([base], 3, out, seed=7, unfiltered=False, resume=True)
    assert done["throughput"]["resumed_runs"] == 3
    assert done["throughput"]["runs"] == 0
    monkeypatch.undo()
    monkeypatch.setattr(campaign, "run_scenario", fake_run)
    # Another seed draws other scenarios: nothing is taken back for them.
    flown.clear()
    campaign.run_campaign([base], 3, out, seed=8, unfiltered=False, resume=True)
    assert len(flown) == 3


def test_a_run_is_taken_back_only_for_the_code_that_flew_it(tmp_path, monkeypatch) -> None:
    from companion.sim import campaign

    journal = campaign.CampaignJournal(tmp_path / "runs.jsonl", resume=True)
    base = load_scenario("hallway")
    journal.record("hallway-000-filter", journal.digest(base), {"min_distance_m": 1.0})
    again = campaign.CampaignJournal(tmp_path / "runs.jsonl", resume=True)
    assert again.result_for("hallway-000-filter", again.digest(base)) is not None
    monkeypatch.setattr(campaign, "code_digest", lambda: "another version")
    assert again.result_for("hallway-000-filter", again.digest(base)) is None


def test_the_local_cluster_takes_none_of_dasks_default_ports() -> None:
    """Dask's scheduler listens on 8786 and serves HTTP (health, metrics, dashboard) on 8787
    unless told otherwise; the campaign's local cluster picks both free."""
    from companion.sim.campaign import dask_executor

    with dask_executor(1) as executor:
        scheduler = executor.cluster.scheduler
        assert scheduler.http_server.port not in (8786, 8787)
        assert not scheduler.address.endswith((":8786", ":8787"))


def test_a_campaign_against_px4_is_full_mode_only(tmp_path) -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "companion.cli", "campaign", "--worlds", "random", "--runs", "1",
         "--fast", "--autopilot", "px4", "--out", str(tmp_path / "c")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "--fast flies its own in-process autopilot, not PX4" in proc.stderr
    assert not (tmp_path / "c").exists()
