"""How far the map a run flew on is from the true surfaces: any ``companion sim`` run, on the
mock or on PX4 SITL, where the map is built on the autopilot's estimate.

    .venv/bin/python scripts/map_on_truth.py RUN_DIR [RUN_DIR ...] [--channel /cloud] [--json FILE]

RUN_DIR is a ``companion sim SCENARIO --out RUN_DIR`` folder (its ``summary.json`` names the
scenario and the flight log). Every point of every ``/cloud`` record (each scan as the map
took it: placed in the estimate's frame with the pose perception was given) is measured
against the scenario's scene (the simulator's truth frame; PX4 SITL starts at its origin
facing north, as ``companion sim`` flies it): the share within 0.1 m and 0.2 m of a true
surface, the median, p95 and max distance, over the distinct points (one per 5 cm cell, so
a wall seen for a minute counts once), and by range from the vehicle (its logged position at
the record; every point counted): within 5 m (what the filter acts on), 5-10 m, beyond.
``--channel /obstacles`` measures what the filter was
handed instead, which also holds the blind cones' assumed surfaces (not on any true one).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from companion.flightlog.log import read_log
from companion.sim.scenario import load_scenario, seen_from_start
from companion.sim.scene import Scene


def measure(run_dir: Path, channel: str = "/cloud") -> dict:
    summary = json.loads((run_dir / "summary.json").read_text())
    scenario = load_scenario(summary["scenario"])
    if summary.get("autopilot") == "px4" and (
        any(scenario.start.north_east_m) or scenario.start.yaw_deg
    ):
        scenario = seen_from_start(scenario)
    scene = Scene(scenario.scene, threads=1)
    log = read_log(Path(summary["flight_log"]))
    records = log[channel]
    points = [np.asarray(r["points_ned_m"], dtype=float).reshape(-1, 3) for r in records]
    t_control = np.array([m["t_s"] for m in log["/control"]])
    at = [np.searchsorted(t_control, r["t_s"]).clip(0, len(t_control) - 1) for r in records]
    vehicle = [np.asarray(log["/control"][i]["position_ned_m"], dtype=float) for i in at]
    ranges = np.concatenate(
        [np.linalg.norm(p - v, axis=1) for p, v in zip(points, vehicle, strict=True)]
    ) if points else np.zeros(0)  # fmt: skip
    every = scene.distance(np.concatenate(points)) if points else np.zeros(0)
    bands = {}
    for name, lo, hi in (("0-5 m", 0.0, 5.0), ("5-10 m", 5.0, 10.0), ("10+ m", 10.0, np.inf)):
        inside = (ranges >= lo) & (ranges < hi)
        bands[name] = float(np.mean(every[inside] <= 0.1)) if inside.any() else None
    cloud = np.concatenate([p for p in points if len(p)]) if points else np.zeros((0, 3))
    distinct = np.unique(np.round(cloud / 0.05).astype(np.int64), axis=0) * 0.05
    d = scene.distance(distinct) if len(distinct) else np.zeros(0)
    return {
        "run": str(run_dir),
        "channel": channel,
        "scenario": summary["scenario"],
        "autopilot": summary.get("autopilot"),
        "verdict": summary.get("verdict"),
        "points": len(distinct),
        "within_0.1_m": float(np.mean(d <= 0.1)) if len(d) else None,
        "within_0.2_m": float(np.mean(d <= 0.2)) if len(d) else None,
        "median_m": float(np.median(d)) if len(d) else None,
        "p95_m": float(np.percentile(d, 95)) if len(d) else None,
        "max_m": float(d.max()) if len(d) else None,
        "within_0.1_m_by_range": bands,
    }


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--channel", default="/cloud", choices=["/cloud", "/obstacles"])
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = [measure(run, args.channel) for run in args.runs]
    print(f"{'scenario':<10} {'autopilot':<9} {'points':>7} {'<=0.1 m':>8} {'<=0.2 m':>8} "
          f"{'median':>7} {'p95':>6} {'max':>6}   <=0.1 m at 0-5 / 5-10 / 10+ m")  # fmt: skip
    for r in rows:
        if not r["points"]:
            print(f"{r['scenario']:<10} {r['autopilot'] or '':<9} no mapped points")
            continue
        print(
            f"{r['scenario']:<10} {r['autopilot'] or '':<9} {r['points']:>7} "
            f"{r['within_0.1_m']:>8.1%} {r['within_0.2_m']:>8.1%} {r['median_m']:>7.3f} "
            f"{r['p95_m']:>6.3f} {r['max_m']:>6.3f}   "
            + " / ".join(
                "-" if x is None else f"{x:.1%}" for x in r["within_0.1_m_by_range"].values()
            )
        )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
