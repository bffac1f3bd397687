"""``companion bench sim``: what a fast-mode run costs, per simulated LiDAR, side by side.

Each scenario is flown once per LiDAR model on the simulated clock, one after the other in
this process (one core), with the same seed: the runs differ only in the sensor. The table
gives the wall time per flown second, its ratio to the first model (the ratio is what to
quote on a shared machine), what that means for a campaign of a thousand runs, and the
minimum distance to a surface, so that a cheaper sensor is not bought with a different
answer.

A second table splits each run's CPU time (the process's own, which the machine's other load
does not inflate the way it does the wall clock) by stage, per simulated second, against the
budget a target speed-up leaves (``--target-speedup``, 20x real time per core: 50 ms per
simulated second). The simulator's stages (the LiDAR's ray casting, the cloud's encoding) are
a floor no change to the product can lower.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from ..sim.scenario import LidarSpec, load_scenario
from .common import machine_info, publish

DEFAULT_LIDARS = ("64x1024", "64x512", "32x512")
STAGES = ("simulated lidar", "cloud encoding", "perception", "app ticks", "physics and the rest")
SIMULATOR_STAGES = ("simulated lidar", "cloud encoding")


def main(
    scenarios: list[str],
    lidars: list[str],
    duration_s: float,
    json_path: Path | None,
    campaign_runs: int = 1000,
    cores: int | None = None,
    target_speedup: float = 20.0,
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
                    "cpu_ms_per_simulated_s": {
                        k: 1000 * v / summary["simulated_s"]
                        for k, v in summary["cpu_s_by_stage"].items()
                    },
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
        "target_speedup": target_speedup,
        "duration_s": duration_s,
        "campaign_runs": campaign_runs,
        "cores": cores,
        "rows": rows,
    }
    lines.append(
        f"(campaign: {campaign_runs} runs of each scenario's full duration plus takeoff, "
        f"on {cores} cores at once)"
    )
    lines += ["", *_stage_table(rows, target_speedup)]
    publish("\n".join(lines), result, json_path)
    return result


def _stage_table(rows: list[dict], target_speedup: float) -> list[str]:
    """CPU ms per simulated second by stage, the simulator's floor, and the budget."""
    budget_ms = 1000.0 / target_speedup
    short = ("lidar", "encode", "perception", "ticks", "rest")
    header = (
        f"{'scenario':>9} | {'lidar':>8} | "
        + " | ".join(f"{s:>10}" for s in short)
        + f" | {'total':>6} | {'sim floor':>9} | {'x real time':>11}"
    )
    lines = [
        f"CPU ms per simulated second, by stage ({target_speedup:g}x real time per core: "
        f"{budget_ms:.0f} ms)",
        header,
    ]
    for r in rows:
        ms = r["cpu_ms_per_simulated_s"]
        total = sum(ms.values())
        floor = sum(ms.get(s, 0.0) for s in SIMULATOR_STAGES)
        lines.append(
            f"{r['scenario']:>9} | {r['lidar']:>8} | "
            + " | ".join(f"{ms.get(s, 0.0):>10.0f}" for s in STAGES)
            + f" | {total:>6.0f} | {floor:>9.0f} | {1000 / total:>11.1f}"
        )
    lines.append(
        "(sim floor: the simulated LiDAR and the cloud's encoding, which the product does not "
        "run; x real time: simulated seconds per CPU second)"
    )
    return lines
