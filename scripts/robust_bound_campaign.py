"""Draws of scripts/scenarios/unlearnt-hover.yaml with the measured delta_a and without it.

    .venv/bin/python scripts/robust_bound_campaign.py [--runs 16] [--seed 0] [--jobs 2] \
        [--json OUT]

Each draw is the campaign's randomisation of the scenario (start, operator speed, wind, mass
0.92-1.12x, hover throttle 0.9-1.1x of 0.47 against the 0.50 believed and never learnt), so
the model's acceleration error at rest is ``e = g (1 - hover_true / 0.50)``, -0.3 to +1.5
m/s^2 (positive: believed away from the ceiling). Every draw flies twice in fast mode: with
delta_a measured (inside the bound) and with it off (outside). Per run the table gives e,
delta_a as flown, where the chain says the vehicle settles (``core/model_error.py``,
``settled_distance_m``, with the composite's offset as flown), where it settled in the app's
view and the truth's closest approach; then per variant the runs below eps - 0.02 m and the
derivation's error. The table behind docs/design.md's "One robust barrier".
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from companion.config import parse_settings
from companion.core.filter import class_k
from companion.core.model_error import settled_distance_m
from companion.flightlog.log import read_log
from companion.sim.campaign import Randomisation, _fast_run, dask_executor, randomise
from companion.sim.scenario import load_scenario

EPS_M = 0.5
SCENARIO = Path(__file__).parent / "scenarios" / "unlearnt-hover.yaml"


def settled(summary: dict) -> dict:
    ticks = [m for m in read_log(summary["flight_log"])["/control"] if m["state"] == "flying"]
    end = ticks[-200:]
    return {
        "r": float(np.median([math.sqrt(max(m["nu0_min"] + EPS_M**2, 0.0)) for m in end])),
        "offset": float(np.median([m["nu2_min"] - m["h1"] for m in end])),
        "delta_a": float(np.median([m["accel_margin_m_s2"] for m in end])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    base = load_scenario(str(SCENARIO))
    believed = base.app["px4"]["hover_throttle"]
    core = parse_settings({})
    poles = (-core.cbf.p0, -core.cbf.p1)
    k = functools.partial(class_k, core.filter)
    lag = core.settings.px4.actuation_lag_s
    rng = np.random.default_rng(args.seed)
    draws = [randomise(base, rng, Randomisation()) for _ in range(args.runs)]
    variants = {
        "measured": {},
        "not measured": {"cbf": {"model_error_window_s": None}},
    }
    out = Path(tempfile.mkdtemp(prefix="robust-bound-"))
    with dask_executor(args.jobs) as pool:
        futures = {}
        for i, draw in enumerate(draws):
            for name, extra in variants.items():
                flown = draw.with_changes(app={**draw.app, **extra})
                path = out / f"{name.replace(' ', '-')}-{i}"
                futures[(name, i)] = pool.submit(_fast_run, flown, path, True)
        results = {key: future.result() for key, future in futures.items()}
    rows = []
    for (name, i), summary in sorted(results.items(), key=lambda item: (item[0][0], item[0][1])):
        error = 9.81 * (1.0 - draws[i].truth.hover_throttle / believed)
        view = settled(summary)
        # The robust chain takes every obstacle as accelerating towards the vehicle at
        # delta_a: what is left uncovered of an error believed away is e - delta_a.
        uncovered = error - view["delta_a"]
        derived = settled_distance_m(uncovered, uncovered * lag, view["offset"], poles, k, EPS_M)
        rows.append({"variant": name, "draw": i, "error_m_s2": error, **view,
                     "derived_m": derived, "truth_min_m": summary["min_distance_m"]})  # fmt: skip
    print("| variant | draw | e (m/s^2) | delta_a flown | derived | app's view | truth's closest |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['variant']} | {r['draw']} | {r['error_m_s2']:+.2f} | {r['delta_a']:.2f} | "
              f"{r['derived_m']:.3f} m | {r['r']:.3f} m | {r['truth_min_m']:.3f} m |")  # fmt: skip
    print()
    print("| variant | runs | below eps - 0.02 m | closest | derived - app's view p50 / max |")
    print("| --- | --- | --- | --- | --- |")
    for name in variants:
        mine = [r for r in rows if r["variant"] == name]
        gaps = np.array([r["derived_m"] - r["r"] for r in mine])
        below = sum(r["truth_min_m"] < EPS_M - 0.02 for r in mine)
        closest = min(r["truth_min_m"] for r in mine)
        print(f"| {name} | {len(mine)} | {below} | {closest:.3f} m | "
              f"{np.median(gaps):+.3f} / {gaps[np.argmax(abs(gaps))]:+.3f} m |")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
