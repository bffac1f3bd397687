"""``companion campaign``: randomised runs of scenarios, with the filter and without it.

Each run is a full ``companion sim`` run (real MAVLink and Zenoh, processes of its own, ports
picked free, so several run at once in isolation) of a scenario with its start pose, operator
aggressiveness, wind, mass and hover throttle drawn at random from a seeded generator. The
same draws fly once with the filter and once without, so that the table compares like with
like.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import math
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .path_table import summarise_paths
from .run_sim import run_scenario
from .scenario import Scenario, ScenarioError
from .scene import Scene


@dataclass(frozen=True)
class Randomisation:
    start_jitter_m: float = 0.5
    yaw_jitter_deg: float = 20.0
    speed_factor: tuple[float, float] = (0.7, 1.4)  # operator aggressiveness
    max_wind_m_s: float = 1.0  # added to the scenario's wind, in a random direction
    mass_factor: tuple[float, float] = (0.92, 1.12)
    hover_throttle_factor: tuple[float, float] = (0.9, 1.1)
    min_start_clearance_m: float = 1.0


# Without the filter the map steers nothing: only its freshness counts (stale perception
# brakes), so a fast twin sees the scene through a coarse LiDAR at the same 10 Hz.
TWIN_LIDAR = {"beams": 16, "columns": 256}


def twin_of(drawn: Scenario) -> Scenario:
    """The draw as its unfiltered twin flies it in fast mode: the same in every respect but
    the simulated LiDAR's resolution (TWIN_LIDAR), a third of the run's cost."""
    return drawn.with_changes(lidar=drawn.lidar.model_copy(update=TWIN_LIDAR))


def randomise(scenario: Scenario, rng: np.random.Generator, r: Randomisation) -> Scenario:
    scene = Scene(scenario.scene, threads=1)
    for _ in range(100):
        ne = np.array(scenario.start.north_east_m) + rng.uniform(-1, 1, 2) * r.start_jitter_m
        start = np.array([ne[0], ne[1], -scenario.altitude_m])
        if scene.clearance(start)[0] >= r.min_start_clearance_m:
            break
    else:
        raise ScenarioError(
            f"{scenario.name}: no start within {r.start_jitter_m} m of its own has "
            f"{r.min_start_clearance_m} m of clearance (campaign --start-clearance-m)"
        )
    factor = float(rng.uniform(*r.speed_factor))
    op = scenario.operator.model_copy(
        update={
            "speed_m_s": scenario.operator.speed_m_s * factor,
            "velocity_ned_m_s": tuple(v * factor for v in scenario.operator.velocity_ned_m_s),
        }
    )
    # Around the scenario's own wind, not instead of it: a windy scene stays windy.
    heading = rng.uniform(0, 2 * math.pi)
    extra = rng.uniform(0, r.max_wind_m_s)
    base_wind = scenario.wind_ned_m_s
    truth = scenario.truth.model_copy(
        update={
            "mass_kg": scenario.truth.mass_kg * float(rng.uniform(*r.mass_factor)),
            "hover_throttle": float(
                np.clip(scenario.truth.hover_throttle * rng.uniform(*r.hover_throttle_factor),
                        0.1, 0.9)
            ),
        }
    )  # fmt: skip
    return scenario.with_changes(
        start=scenario.start.model_copy(
            update={
                "north_east_m": (float(ne[0]), float(ne[1])),
                "yaw_deg": scenario.start.yaw_deg + float(rng.uniform(-1, 1) * r.yaw_jitter_deg),
            }
        ),
        operator=op,
        wind_ned_m_s=(
            base_wind[0] + extra * math.cos(heading),
            base_wind[1] + extra * math.sin(heading),
            base_wind[2],
        ),
        truth=truth,
        seed=int(rng.integers(0, 2**31)),
    )


def run_campaign(
    scenarios: list[Scenario],
    runs: int,
    out_dir: str | Path,
    jobs: int = 1,
    seed: int = 0,
    unfiltered: bool = True,
    randomisation: Randomisation | None = None,
    fast: bool = False,
    randomise_draws: bool = True,
    scheduler: str | None = None,
    resume: bool = False,
    autopilot: str = "mock",
) -> dict:
    """``fast``: each run on the simulated clock in a process of its own (``jobs`` at once),
    instead of the full MAVLink/Zenoh setup. ``randomise_draws`` False: each scenario is one
    draw as it is (generated worlds carry their own randomness), ``runs`` ignored.

    ``campaign.json`` holds every draw whole (``draws``, each flown with the filter and
    without), and each run's ``draw`` index into it: ``companion sim --draw FILE:K``
    re-flies draw K alone.

    Fast runs are distributed with Dask: a ``LocalCluster`` of ``jobs`` single-threaded
    worker processes by default, or the cluster whose scheduler is at ``scheduler``
    (``tcp://HOST:8786``; its workers need this package installed, and write each run's
    folder on their own machine under ``out_dir``).

    Each finished run is appended to ``runs.jsonl`` at once (CampaignJournal), so a campaign
    stopped part-way loses only the runs in flight; ``resume`` takes the runs it holds for
    the very same flown scenario instead of flying them again.

    ``autopilot`` "px4": full runs against PX4 SITL, a PX4 of its own for each run (an
    instance of its own: ``jobs`` may be more than one), judged by SIH's truth."""
    from tqdm import tqdm

    out = Path(out_dir)
    journal = CampaignJournal(out / "runs.jsonl", resume)
    rng = np.random.default_rng(seed)
    r = randomisation or Randomisation()
    tasks, draws = [], []
    for scenario in scenarios:
        for k in range(runs if randomise_draws else 1):
            drawn = randomise(scenario, rng, r) if randomise_draws else scenario
            draws.append(drawn)
            for filt in (True, False) if unfiltered else (True,):
                name = f"{drawn.name}-{k:03d}-{'filter' if filt else 'nofilter'}"
                # A generated world's group is its kind (room-17 -> room).
                group = scenario.name if randomise_draws else scenario.name.rsplit("-", 1)[0]
                flown = drawn if filt or not fast else twin_of(drawn)
                tasks.append((group, filt, flown, out / name, len(draws) - 1))
    results, to_fly = [], []
    for group, filt, flown, path, draw in tasks:
        digest = journal.digest(flown, autopilot)
        done = journal.result_for(path.name, digest)
        if done is None:
            to_fly.append((group, filt, flown, path, draw, digest))
        else:
            results.append({**done, "scenario": group, "filter": filt, "draw": draw})
    resumed = len(results)
    started = time.monotonic()
    # Fast runs are CPU-bound: processes on a Dask cluster, local or not. A full run is a set
    # of processes of its own; a thread only supervises it. Nothing left: no cluster at all.
    if not to_fly:
        pool = contextlib.nullcontext()
    elif fast:
        pool = dask_executor(jobs, scheduler)
    else:
        pool = ThreadPoolExecutor(max_workers=jobs)
    with pool, tqdm(total=len(to_fly), desc="campaign", unit="run") as bar:
        futures = {}
        for name, filt, drawn, path, draw, digest in to_fly:
            if fast:
                future = pool.submit(_fast_run, drawn, path, filt)
            else:
                future = pool.submit(run_scenario, drawn, path, filt, None, False, autopilot)
            futures[future] = (name, filt, path, draw, digest)
        for future in as_completed(futures):
            name, filt, path, draw, digest = futures[future]
            head = {"scenario": name, "filter": filt, "run": str(path), "draw": draw}
            try:
                results.append({**future.result(), **head})
                journal.record(path.name, digest, results[-1])
            except Exception as exc:  # a run that could not fly is reported, not hidden
                results.append({**head, "error": f"{type(exc).__name__}: {exc}"})
            bar.update(1)
    results.sort(key=lambda run: (run["draw"], not run["filter"]))
    table = summarise_campaign(results)
    flown_now = [r for r in results if not r.get("resumed")]
    throughput = {  # of the runs flown by this call, not those it resumed
        "runs": len(flown_now),
        "resumed_runs": resumed,
        "jobs": jobs,
        "mode": "fast" if fast else "full",
        "autopilot": "in-process" if fast else autopilot,
        "wall_s": time.monotonic() - started,
        "flown_s": sum(r.get("flown_s", 0.0) for r in flown_now),
        "simulated_s": sum(r.get("simulated_s", 0.0) for r in flown_now),  # fast mode only
    }
    result = {
        "table": table,
        "path_table": summarise_paths(results),
        "worst": worst_run(results),
        "throughput": throughput,
        "runs": results,
        "draws": [d.model_dump(mode="json") for d in draws],
    }
    (out / "campaign.json").write_text(json.dumps(result, indent=2))
    return result


@functools.cache
def code_digest() -> str:
    """SHA-256 over this package's Python sources, by path: what a run's result depends on."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class CampaignJournal:
    """``runs.jsonl``: one line a finished run (its folder's name, a digest of the scenario
    it flew, its result), appended and flushed as each run ends.

    A run is taken back only for the same folder name, the same scenario and the same code
    (a digest of the package's sources, ``code_digest``): a campaign resumed with another
    seed, LiDAR or duration, or after a change to the product, flies its runs again. A line
    cut short by a kill is skipped. Runs that failed to fly are not recorded, so a resume
    retries them."""

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.done: dict[tuple[str, str], dict] = {}
        if path.exists() and not resume:
            raise ScenarioError(
                f"{path} holds a campaign's runs: --resume to go on with it, or another --out"
            )
        if resume and path.exists():
            text = path.read_text()
            for line in text.splitlines():
                try:
                    entry = json.loads(line)
                    self.done[(entry["run_name"], entry["digest"])] = entry["result"]
                except (ValueError, KeyError, TypeError):
                    continue
            if text and not text.endswith("\n"):
                # A line cut short by a kill: end it, or the next record would be glued to
                # it and lost to the resume after this one.
                with path.open("a") as f:
                    f.write("\n")
        path.parent.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def digest(flown: Scenario, autopilot: str = "mock") -> str:
        text = json.dumps(flown.model_dump(mode="json"), sort_keys=True) + code_digest()
        if autopilot != "mock":  # the same draw against another autopilot is another run
            text += autopilot
        return hashlib.sha256(text.encode()).hexdigest()

    def result_for(self, run_name: str, digest: str) -> dict | None:
        """The result recorded for ``run_name`` flown as ``digest`` (``digest(scenario)``)."""
        result = self.done.get((run_name, digest))
        return None if result is None else {**result, "resumed": True}

    def record(self, run_name: str, digest: str, result: dict) -> None:
        entry = {"run_name": run_name, "digest": digest, "result": result}
        with self.path.open("a") as f:
            f.write(json.dumps(entry) + "\n")


class _DaskExecutor:
    """A ``concurrent.futures`` executor over a Dask client, closing what it opened."""

    def __init__(self, client, cluster) -> None:
        self.client, self.cluster = client, cluster
        self._executor = client.get_executor(pure=False)

    def submit(self, fn, *args):
        return self._executor.submit(fn, *args)

    def __enter__(self) -> _DaskExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def dask_executor(jobs: int, scheduler: str | None = None) -> _DaskExecutor:
    """Dask's client on ``scheduler``, or on a local cluster of ``jobs`` worker processes
    (one thread each: a run is CPU-bound and Open3D's threads are limited to one per run)
    with every port picked free: the scheduler's HTTP server (health, metrics, and the
    dashboard where Bokeh is installed) too, which without a port of its own takes Dask's
    default 8787."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ScenarioError(
            "a fast campaign needs Dask: pip install 'companion[campaign]' (distributed)"
        ) from None
    if scheduler is not None:
        return _DaskExecutor(Client(scheduler, timeout=30), None)
    cluster = LocalCluster(
        n_workers=jobs,
        threads_per_worker=1,
        processes=True,
        scheduler_port=0,
        dashboard_address=":0",
        silence_logs=50,
    )
    return _DaskExecutor(Client(cluster), cluster)


def format_throughput(t: dict) -> str:
    """One line: how long the campaign took against what it flew."""
    flown_per_wall = t["flown_s"] / t["wall_s"] if t["wall_s"] > 0 else math.nan
    return (
        f"{t['runs']} runs ({t['mode']} mode, {t['jobs']} at once): {t['flown_s']:.0f} s flown "
        f"in {t['wall_s']:.0f} s, {flown_per_wall:.1f} flight-seconds per second"
        + (f" ({t['resumed_runs']} more runs resumed)" if t.get("resumed_runs") else "")
    )


def _fast_run(scenario: Scenario, path: Path, filter_enabled: bool) -> dict:
    """One fast run in a pool worker. Its log goes to the run's folder (``app.log``), as a
    full run's does: the console is the progress bar's."""
    import logging

    from .fast import run_fast

    path.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path / "app.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s %(message)s"))
    root = logging.getLogger()
    saved, level = root.handlers[:], root.level
    root.handlers, root.level = [handler], logging.INFO
    try:
        return run_fast(scenario, path, filter_enabled)
    finally:
        root.handlers, root.level = saved, level
        handler.close()


def summarise_campaign(results: list[dict]) -> list[dict]:
    rows = []
    for name in sorted({r["scenario"] for r in results}):
        for filt in (True, False):
            group = [r for r in results if r["scenario"] == name and r["filter"] == filt]
            if not group:
                continue
            flown = [r for r in group if "error" not in r]
            d = np.array([r["min_distance_m"] for r in flown]) if flown else np.zeros(0)
            shares = [r["speed_share"] for r in flown if r.get("speed_share") is not None]
            rows.append(
                {
                    "scenario": name,
                    "filter": filt,
                    "runs": len(group),
                    "failed_to_fly": len(group) - len(flown),
                    "collisions": sum(1 for r in flown if r["collision"]),
                    "below_eps": sum(1 for r in flown if r.get("verdict") == "below eps"),
                    "void": sum(1 for r in flown if r.get("verdict") == "void"),
                    "min_distance_m": float(d.min()) if d.size else None,
                    "median_min_distance_m": float(np.median(d)) if d.size else None,
                    "median_speed_share": float(np.median(shares)) if shares else None,
                    # Without the filter a draw should be dangerous (a collision or below
                    # eps); one that is not tested nothing.
                    "dangerous": sum(
                        1 for r in flown if r["collision"] or r.get("verdict") == "below eps"
                    ),
                }
            )
    return rows


def worst_run(results: list[dict]) -> dict | None:
    """The filtered run that came nearest a surface (its figures and how to re-fly it)."""
    flown = [r for r in results if r["filter"] and "error" not in r]
    if not flown:
        return None
    r = min(flown, key=lambda run: run["min_distance_m"])
    keys = ("scenario", "draw", "run", "verdict", "min_distance_m", "speed_share",
            "min_h1", "intervention_share", "relaxed_ticks")  # fmt: skip
    return {k: r.get(k) for k in keys}


def format_worst(worst: dict | None, campaign_json: Path, autopilot: str = "in-process") -> str:
    """One line; ``autopilot`` is the throughput's: the re-fly flies what the campaign did."""
    if worst is None:
        return "worst run: none flew"
    share = worst.get("speed_share")
    return (
        f"worst run: draw {worst['draw']} ({worst['scenario']}) {worst['verdict']}, "
        f"{worst['min_distance_m']:.3f} m from a surface, "
        f"{'n/a' if share is None else f'{share:.0%}'} of the commanded speed, "
        f"{worst.get('relaxed_ticks')} ticks with a row given up; re-fly: "
        f"companion sim --draw {campaign_json}:{worst['draw']} "
        + ("--fast" if autopilot == "in-process" else f"--autopilot {autopilot}")
    )


def format_table(rows: list[dict]) -> str:
    lines = [
        f"{'scenario':>10} | {'filter':>6} | {'runs':>4} | {'collisions':>10} | "
        f"{'below eps':>9} | {'void':>4} | {'min dist m':>10} | {'median min dist m':>17} | "
        f"{'speed flown':>11} | failed",
    ]
    for r in rows:

        def f(x):
            return "n/a" if x is None else f"{x:.2f}"

        lines.append(
            f"{r['scenario']:>10} | {'on' if r['filter'] else 'OFF':>6} | {r['runs']:>4} | "
            f"{r['collisions']:>10} | {r.get('below_eps', 0):>9} | {r.get('void', 0):>4} | "
            f"{f(r['min_distance_m']):>10} | "
            f"{f(r['median_min_distance_m']):>17} | {f(r.get('median_speed_share')):>11} | "
            f"{r['failed_to_fly']}"
        )
    return "\n".join(lines)


def load_draw(reference: str) -> Scenario:
    """Draw K of a campaign, from ``CAMPAIGN_JSON:K``, checked as a scenario file is."""
    from .scenario import scenario_from_data

    path_text, sep, index_text = reference.rpartition(":")
    if not sep or not index_text.isdigit():
        raise ScenarioError(f"--draw {reference!r}: give CAMPAIGN_JSON:K, e.g. campaign.json:17")
    path = Path(path_text)
    try:
        draws = json.loads(path.read_text())["draws"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ScenarioError(f"--draw {reference!r}: no campaign draws in {path}: {exc}") from None
    k = int(index_text)
    if not 0 <= k < len(draws):
        raise ScenarioError(f"--draw {reference!r}: {path} has draws 0-{len(draws) - 1}")
    return scenario_from_data(draws[k], path.resolve().parent, f"{path}:{k}")
