"""``companion campaign``: randomised runs of scenarios (or generated worlds), with the filter
and without it. Exit 1 for a filtered run that collided or came below eps, or a void run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .options import add_lidar_argument, add_path_arguments, no_px4_sitl_error, path_of

NAME = "campaign"
HELP = "randomised runs of scenarios, with the filter and without it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenarios", nargs="*", help="built-in names or YAML files")
    parser.add_argument(
        "--worlds",
        choices=["random"],
        default=None,
        help="fly --runs generated worlds (rooms, corridors, forests, poles and wires) instead",
    )
    parser.add_argument("--runs", type=int, default=5, help="random draws per scenario")
    parser.add_argument("--jobs", type=int, default=1, help="runs flown at once")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration-s", type=float, default=None)
    parser.add_argument("--no-unfiltered", action="store_true", help="skip the runs without")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on with the campaign in --out: its finished runs (runs.jsonl) are not flown again",
    )
    parser.add_argument(
        "--fast", action="store_true", help="one process per run on a simulated clock"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="fast runs on this Dask cluster (tcp://HOST:8786) instead of a local one",
    )
    parser.add_argument(
        "--autopilot",
        choices=["mock", "px4"],
        default="mock",
        help="full runs against the mocked PX4 or PX4 SITL (each run a PX4 of its own; judged "
        "by SIH's truth; the draws' wind and mass do not apply there)",
    )
    parser.add_argument(
        "--start-clearance-m",
        type=float,
        default=1.0,
        help="each drawn start's distance from every surface (default %(default)s m)",
    )
    add_path_arguments(parser)
    add_lidar_argument(parser)


def _error(text: str) -> int:
    print(f"error: {text}", file=sys.stderr)
    return 2


def _scenarios(args: argparse.Namespace):
    from ..sim.scenario import LidarSpec, load_scenario

    path = path_of(args)
    if args.worlds is not None:
        from ..sim.worlds import generate_world, world_seeds

        if path is None:
            scenarios = [generate_world(seed) for seed in world_seeds(args.seed, args.runs)]
        else:
            scenarios = _path_worlds(args.seed, args.runs, *path)
    else:
        scenarios = [load_scenario(name) for name in args.scenarios]
        if path is not None:
            from ..sim.planner import path_scenario

            scenarios = [path_scenario(s, *path) for s in scenarios]
    if args.lidar is not None:
        lidar = LidarSpec.parse(args.lidar)
        scenarios = [s.with_changes(lidar=lidar) for s in scenarios]
    return scenarios


def _path_worlds(seed: int, runs: int, clearance_m: float, speed_m_s: float) -> list:
    """``runs`` generated worlds that have a path of the clearance, in seed order (a world
    without one, a 2.2 m corridor at 1.5 m, is passed over; at most 20 x ``runs`` tried)."""
    from ..sim.planner import path_scenario
    from ..sim.scenario import ScenarioError
    from ..sim.worlds import generate_world, world_seeds

    found = []
    for world_seed in world_seeds(seed, 20 * runs):
        try:
            found.append(path_scenario(generate_world(world_seed), clearance_m, speed_m_s))
        except ScenarioError:  # no path (NoPathError), or no clear start
            continue
        if len(found) == runs:
            return found
    raise ScenarioError(f"only {len(found)} of {20 * runs} worlds have a path at {clearance_m} m")


def run(args: argparse.Namespace) -> int:
    import time

    from ..sim.campaign import (
        Randomisation,
        format_table,
        format_throughput,
        format_worst,
        run_campaign,
    )
    from ..sim.path_table import format_path_table
    from ..sim.scenario import ScenarioError

    if bool(args.scenarios) == (args.worlds is not None):
        return _error("give scenarios or --worlds random, not both or neither")
    try:
        scenarios = _scenarios(args)
    except (ScenarioError, ValueError) as exc:
        return _error(str(exc))
    if args.runs < 1 or args.jobs < 1:
        return _error("--runs and --jobs must be >= 1")
    if not args.start_clearance_m >= 0.0:
        return _error("--start-clearance-m must be >= 0")
    if args.duration_s is not None:
        scenarios = [s.with_changes(duration_s=args.duration_s) for s in scenarios]
    if args.resume and args.out is None:
        return _error("--resume needs the campaign's --out")
    if args.autopilot == "px4":
        if args.fast:
            return _error("--fast flies its own in-process autopilot, not PX4")
        if problem := no_px4_sitl_error():
            return _error(problem)
    out = args.out or Path("sim-results") / f"campaign-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        result = run_campaign(
            scenarios,
            args.runs,
            out,
            args.jobs,
            args.seed,
            unfiltered=not args.no_unfiltered,
            randomisation=Randomisation(min_start_clearance_m=args.start_clearance_m),
            fast=args.fast,
            # A path is planned for its draw's start: a named scenario flies it as it is.
            randomise_draws=args.worlds is None and args.operator != "path",
            scheduler=args.scheduler,
            resume=args.resume,
            autopilot=args.autopilot,
        )
    except ScenarioError as exc:
        return _error(str(exc))
    print(format_table(result["table"]))
    if result["path_table"]:
        print("getting in the way (path operators):")
        print(format_path_table(result["path_table"]))
    print(format_throughput(result["throughput"]))
    print(format_worst(result["worst"], out / "campaign.json", result["throughput"]["autopilot"]))
    print(f"wrote {out / 'campaign.json'}")
    # Failure: a run with the filter on that collided or came below eps, or any void run
    # (one that did not fly what it was for), or one that failed to fly at all.
    rows = result["table"]
    broken = sum(r["collisions"] + r.get("below_eps", 0) for r in rows if r["filter"])
    void = sum(r.get("void", 0) + r["failed_to_fly"] for r in rows)
    if void:
        print(f"{void} run(s) void or failed to fly: see their folders", file=sys.stderr)
    return 1 if broken or void else 0
