"""``companion bench sim``: what a fast-mode run costs, per simulated LiDAR, side by side.

Each scenario is flown once per LiDAR model on the simulated clock, one after the other in
this process (one core), with the same seed: the runs differ only in the sensor. The table
gives the wall time per flown second, its ratio to the first model (the ratio is what to
quote on a shared machine), what that means for a campaign of a thousand runs, and the
minimum distance to a surface, so that a cheaper sensor is not bought with a different
answer.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from ..sim.scenario import LidarSpec, load_scenario
from .common import machine_info, publish

DEFAULT_LIDARS = ("64x1024", "64x512", "32x512")


def main(
    scenarios: list[str],
    lidars: list[str],
    duration_s: float,
    json_path: Path | None,
    campaign_runs: int = 1000,
    cores: int | None = None,
) -> dict:
    from ..sim.fast import run_fast

    cores = cores or os.cpu_count() or 1
    rows = []
    for name in scenarios:
        base = load_scenario(name)
        full_duration = base.duration_s
        first = None
        for label in lidars:
            scenario = base.with_changes(duration_s=duration_s, lidar=LidarSpec.parse(label))
            t0 = time.perf_counter()
            summary = run_fast(scenario)
            wall = time.perf_counter() - t0
            cost = wall / summary["simulated_s"]  # takeoff included: a campaign pays it too
            first = first if first is not None else cost
            # A campaign run: the takeoff plus the scenario's own duration, at this cost.
            takeoff_s = summary["simulated_s"] - summary["flown_s"]
            campaign_min = campaign_runs * (takeoff_s + full_duration) * cost / cores / 60
            rows.append(
                {
                    "scenario": name,
                    "lidar": label,
                    "simulated_s": summary["simulated_s"],
                    "wall_s": wall,
                    "ms_per_simulated_s": 1000 * cost,
                    "ratio_to_first": cost / first,
                    "campaign_minutes": campaign_min,
                    "min_distance_m": summary["min_distance_m"],
                    "min_nu0": summary.get("min_nu0"),
                    "collision": summary["collision"],
                }
            )
            print(f"  {name} {label}: {1000 * cost:.0f} ms per simulated s", flush=True)
    campaign = f"{campaign_runs} runs, min"
    header = (
        f"{'scenario':>9} | {'lidar':>8} | {'ms / sim s':>10} | {'ratio':>5} | "
        f"{campaign:>15} | {'min dist m':>10} | {'min nu0':>7} | collision"
    )
    lines = [header]
    for r in rows:
        nu0 = "n/a" if r["min_nu0"] is None else f"{r['min_nu0']:.3f}"
        lines.append(
            f"{r['scenario']:>9} | {r['lidar']:>8} | {r['ms_per_simulated_s']:>10.0f} | "
            f"{r['ratio_to_first']:>5.2f} | {r['campaign_minutes']:>15.0f} | "
            f"{r['min_distance_m']:>10.3f} | {nu0:>7} | {'YES' if r['collision'] else 'no'}"
        )
    result = {
        "machine": machine_info(),
        "duration_s": duration_s,
        "campaign_runs": campaign_runs,
        "cores": cores,
        "rows": rows,
    }
    lines.append(
        f"(campaign: {campaign_runs} runs of each scenario's full duration plus takeoff, "
        f"on {cores} cores at once)"
    )
    publish("\n".join(lines), result, json_path)
    return result
