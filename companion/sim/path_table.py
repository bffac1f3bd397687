"""The benchmark of getting in the way, as a campaign's second table: per scenario kind, how
often the filter changed a path-following pilot's command and what it cost against the
unfiltered twin of the same draw (docs/experiments.md, "Getting in the way")."""

from __future__ import annotations

import numpy as np


def summarise_paths(results: list[dict]) -> list[dict]:
    """The benchmark of getting in the way, per scenario kind and over all (``all``): for the
    runs of a path operator, how often the filter changed the command, how fast the path was
    flown (planned over flown time, and the flown time against the unfiltered twin's of the
    same draw), the closest approach with and without the filter, and the collision rows given
    up. Empty when no run followed a path."""
    flown = [r for r in results if "error" not in r and r.get("path")]
    if not flown:
        return []
    twins = {r["draw"]: r for r in flown if not r["filter"]}
    rows = []
    groups = sorted({r["scenario"] for r in flown})
    for name in [*groups, "all"] if len(groups) > 1 else groups:
        mine = [r for r in flown if r["filter"] and name in ("all", r["scenario"])]
        theirs = [twins[r["draw"]] for r in mine if r["draw"] in twins]
        if not mine:
            continue
        changed = np.array([r["intervention_share"] for r in mine])
        ratios = [
            twins[r["draw"]]["path"]["time_to_goal_s"] / r["path"]["time_to_goal_s"]
            for r in mine
            if r["path"]["reached_goal"] and r["draw"] in twins
            and twins[r["draw"]]["path"]["reached_goal"]
        ]  # fmt: skip
        shares = [r["path"]["time_share"] for r in mine if r["path"]["reached_goal"]]
        rows.append(
            {
                "scenario": name,
                "runs": len(mine),
                "reached_goal": sum(r["path"]["reached_goal"] for r in mine),
                "ticks_changed_p50": float(np.median(changed)),
                "ticks_changed_p90": float(np.percentile(changed, 90)),
                "time_share_p50": float(np.median(shares)) if shares else None,
                "time_share_min": float(min(shares)) if shares else None,
                "twin_time_share_p50": _median(
                    [t["path"]["time_share"] for t in theirs if t["path"]["reached_goal"]]
                ),
                "speed_vs_twin_p50": _median(ratios),
                "closest_m": float(min(r["min_distance_m"] for r in mine)),
                "twin_closest_m": float(min(t["min_distance_m"] for t in theirs)) if theirs
                else None,
                "collision_relaxed_ticks": sum(r.get("collision_relaxed_ticks", 0) for r in mine),
                "relaxed_ticks": sum(r.get("relaxed_ticks", 0) for r in mine),
                "below_eps": sum(1 for r in mine if r.get("verdict") in ("below eps", "collision")),
            }
        )  # fmt: skip
    return rows


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def format_path_table(rows: list[dict]) -> str:
    """The benchmark's table (``summarise_paths``); percentages of ticks and of speed."""

    def pct(x):
        return "n/a" if x is None else f"{100 * x:.0f}%"

    def m(x):
        return "n/a" if x is None else f"{x:.2f}"

    lines = [
        f"{'scenario':>10} | {'runs':>4} | {'reached':>7} | {'ticks changed p50/p90':>21} | "
        f"{'path speed p50/min':>18} | {'twin':>4} | {'vs twin':>7} | {'closest m':>9} | "
        f"{'twin m':>6} | rows given up (ticks) | below eps"
    ]
    for r in rows:
        lines.append(
            f"{r['scenario']:>10} | {r['runs']:>4} | {r['reached_goal']:>7} | "
            f"{pct(r['ticks_changed_p50']) + ' / ' + pct(r['ticks_changed_p90']):>21} | "
            f"{pct(r['time_share_p50']) + ' / ' + pct(r['time_share_min']):>18} | "
            f"{pct(r['twin_time_share_p50']):>4} | {pct(r['speed_vs_twin_p50']):>7} | "
            f"{m(r['closest_m']):>9} | {m(r['twin_closest_m']):>6} | "
            f"{r['collision_relaxed_ticks']:>21} | {r['below_eps']}"
        )
    return "\n".join(lines)
