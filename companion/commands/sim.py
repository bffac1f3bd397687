"""``companion sim SCENARIO``: fly a scenario with the real app (mock PX4 or PX4 SITL, the
simulated LiDAR, a scripted operator), or ``--fast`` in one process on a simulated clock.
Exit 0 only for a run that flew its scenario and kept eps."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .options import (
    add_foxglove_argument,
    add_lidar_argument,
    add_path_arguments,
    foxglove_live,
    no_px4_sitl_error,
    path_of,
)

NAME = "sim"
HELP = "fly a scenario: mock PX4, simulated LiDAR, scripted operator, the real app"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", nargs="?", help="a built-in scenario (hallway, forest, ...) or a YAML file"
    )
    parser.add_argument(
        "--draw", default=None, help="re-fly one draw of a campaign: CAMPAIGN_JSON:K (its index)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default sim-results/)"
    )
    parser.add_argument("--no-filter", action="store_true", help="send u_ref unfiltered (compare)")
    parser.add_argument("--duration-s", type=float, default=None, help="override the duration")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument(
        "--autopilot",
        choices=["mock", "px4"],
        default="mock",
        help="fly the mocked PX4, or PX4 SITL with SIH (../shared/px4-sitl or "
        "COMPANION_PX4_SITL); the truth then comes from SIH",
    )
    parser.add_argument(
        "--fast", action="store_true", help="one process on a simulated clock (no sockets)"
    )
    add_path_arguments(parser)
    add_lidar_argument(parser)
    add_foxglove_argument(parser)


def _error(text: str) -> int:
    print(f"error: {text}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    import time

    from ..sim.run_sim import format_summary, run_scenario
    from ..sim.scenario import LidarSpec, ScenarioError, load_scenario

    if (args.scenario is None) == (args.draw is None):
        return _error("give a scenario or --draw CAMPAIGN_JSON:K")
    try:
        if args.draw is not None:
            from ..sim.campaign import load_draw

            scenario = load_draw(args.draw)
        else:
            scenario = load_scenario(args.scenario)
        lidar = None if args.lidar is None else LidarSpec.parse(args.lidar)
        if (path := path_of(args)) is not None:
            from ..sim.planner import path_scenario

            scenario = path_scenario(scenario, *path)
    except (ScenarioError, ValueError) as exc:
        return _error(str(exc))
    if args.duration_s is not None:
        scenario = scenario.with_changes(duration_s=args.duration_s)
    try:
        live = foxglove_live(args.foxglove_live)
    except ValueError as exc:
        return _error(str(exc))
    if live is not None:
        scenario = scenario.with_changes(app={**scenario.app, "foxglove_live": live})
    if lidar is not None:
        scenario = scenario.with_changes(lidar=lidar)
    out = args.out or Path("sim-results") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if args.fast and args.autopilot != "mock":
        return _error("--fast flies its own in-process autopilot, not PX4")
    if args.autopilot == "px4" and (problem := no_px4_sitl_error()):
        return _error(problem)
    if args.fast:
        from ..analysis.plots import plot_log
        from ..flightlog.log import read_log
        from ..sim.fast import run_fast

        summary = run_fast(scenario, out, not args.no_filter)
        if not args.no_figures:
            figures = plot_log(read_log(summary["flight_log"]), out, scenario.name)
            summary["figures"] = [str(p) for p in figures]
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
    else:
        summary = run_scenario(
            scenario, out, not args.no_filter, figures=not args.no_figures,
            autopilot=args.autopilot,
        )  # fmt: skip
    print(format_summary(summary))
    print(f"  summary              {out / 'summary.json'}")
    # Only a run that flew its scenario and kept eps is a success; void is a failure too.
    return 0 if summary["verdict"] == "pass" else 1
