"""Fly chosen generated worlds of a campaign again, filtered, in fast mode, one row each.

    .venv/bin/python scripts/fly_worlds.py [--jobs 2] [--json OUT] [--set section.key=value,...] \
        WORLD_SEED [WORLD_SEED ...]

A WORLD_SEED is the campaign's world seed (``--worlds random --seed 6`` flies 6000000 + k);
``--set`` overrides the app's config as ``scripts/in_the_way_probe.py``'s variants do. Prints
each world's kind, closest approach to the truth, min nu0, the share of the command flown and
the ticks a row was given up: the tool behind re-flying a campaign's closest worlds on new
code (docs/experiments.md).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from px4_hold_probe import parse_variant

from companion.sim.campaign import _fast_run, dask_executor
from companion.sim.worlds import generate_world


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("seeds", type=int, nargs="+")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--set", default="", help="section.key=value,... (the app's config)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    _, overrides = parse_variant(f"x:{args.set}")
    out = Path(tempfile.mkdtemp(prefix="fly-worlds-"))
    with dask_executor(args.jobs) as pool:
        futures = []
        for seed in args.seeds:
            world = generate_world(seed)
            app = {s: dict(v) for s, v in world.app.items()}
            for section, values in overrides.items():
                app.setdefault(section, {}).update(values)
            futures.append((seed, world, pool.submit(_fast_run, world.with_changes(app=app),
                                                     out / str(seed), True)))  # fmt: skip
        rows = []
        for seed, world, future in futures:
            s = future.result()
            rows.append({
                "seed": seed, "kind": world.name, "verdict": s["verdict"],
                "min_distance_m": s["min_distance_m"], "min_nu0": s["min_nu0"],
                "speed_share": s["speed_share"],
                "collision_relaxed_ticks": s.get("collision_relaxed_ticks"),
            })  # fmt: skip
    header = ("world", "kind", "verdict", "min distance", "min nu0", "speed flown",
              "collision rows given up")  # fmt: skip
    print("| " + " | ".join(header) + " |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        share = "n/a" if r["speed_share"] is None else f"{100 * r['speed_share']:.0f}%"
        print(f"| {r['seed']} | {r['kind']} | {r['verdict']} | {r['min_distance_m']:.3f} m | "
              f"{r['min_nu0']:.3f} | {share} | {r['collision_relaxed_ticks']} |")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
