"""How much the filter gets in the way of a path-following pilot, per config variant.

    .venv/bin/python scripts/in_the_way_probe.py [--worlds 8] [--seed 0] [--clearance-m 1.0] \
        [--speed-m-s 1.5] [--scenario tunnel] [--jobs 2] [--json OUT] VARIANT [VARIANT ...]

A VARIANT is ``NAME`` or ``NAME:section.key=value,...`` (values in YAML, as
``scripts/px4_hold_probe.py`` reads them): the app's config overrides. Every variant flies the
same path worlds (``companion campaign --worlds random --operator path``, or ``--scenario``'s
path) in fast mode with the filter, and the unfiltered twins fly once; the table gives per
variant the share of ticks the filter changed (p50 / p90 over the runs), the flown time against
the twin's (p50 / min), the closest approach and the runs below eps. A development tool behind
docs/experiments.md's "Getting in the way"; the figures that count come from ``companion
campaign``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from px4_hold_probe import parse_variant

from companion.commands.campaign import _path_worlds
from companion.sim.campaign import _fast_run, dask_executor, twin_of
from companion.sim.path_table import format_path_table, summarise_paths
from companion.sim.planner import path_scenario
from companion.sim.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="+")
    parser.add_argument("--worlds", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clearance-m", type=float, default=1.0)
    parser.add_argument("--speed-m-s", type=float, default=1.5)
    parser.add_argument("--scenario", default=None, help="a scenario instead of the worlds")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if args.scenario:
        worlds = [path_scenario(load_scenario(args.scenario), args.clearance_m, args.speed_m_s)]
    else:
        worlds = _path_worlds(args.seed, args.worlds, args.clearance_m, args.speed_m_s)
    variants = [parse_variant(v) for v in args.variants]
    out = Path(tempfile.mkdtemp(prefix="in-the-way-"))
    with dask_executor(args.jobs) as pool:
        futures = {}
        for k, world in enumerate(worlds):
            futures[pool.submit(_fast_run, twin_of(world), out / f"twin-{k}", False)] = ("twin", k)
            for name, overrides in variants:
                app = {s: dict(v) for s, v in world.app.items()}
                for section, values in overrides.items():
                    app.setdefault(section, {}).update(values)
                flown = world.with_changes(app=app)
                futures[pool.submit(_fast_run, flown, out / f"{name}-{k}", True)] = (name, k)
        results = {key: future.result() for future, key in futures.items()}
    # Each variant as a "scenario" of the campaign's path table, its runs against the twins.
    runs = []
    for name, _ in variants:
        for k in range(len(worlds)):
            runs.append({**results[(name, k)], "scenario": name, "filter": True, "draw": k})
            runs.append({**results[("twin", k)], "scenario": name, "filter": False, "draw": k})
    rows = [row for row in summarise_paths(runs) if row["scenario"] != "all" or len(variants) == 1]
    print(f"{args.clearance_m} m, {args.speed_m_s} m/s, {len(worlds)} worlds, one row a variant:")
    print(format_path_table(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
