"""The numbers of a flight: CBF minima, how much and how hard the filter intervened, how well
the velocity command was tracked, from a flight log's /control messages (and, in simulation,
the true distance to the scene)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

INTERVENTION_THRESHOLD = 1e-3  # ||u_safe - u_ref|| above this counts as an intervention


def _min(values: list) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return min(finite) if finite else None


def _percentiles(a: np.ndarray) -> dict:
    if a.size == 0:
        return {"mean": None, "p50": None, "p95": None, "max": None}
    return {
        "mean": float(a.mean()),
        "p50": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
    }


def flying_ticks(control: list[dict], since_s: float = -math.inf) -> list[dict]:
    return [m for m in control if m.get("state") == "flying" and m["t_s"] >= since_s]


def intervention_norms(ticks: list[dict]) -> np.ndarray:
    if not ticks:
        return np.zeros(0)
    u_safe = np.array([m["u_safe"] for m in ticks], dtype=float)
    u_ref = np.array([m["u_ref"] for m in ticks], dtype=float)
    return np.linalg.norm(u_safe - u_ref, axis=1)


def velocity_errors(ticks: list[dict]) -> np.ndarray:
    """||v - v_command|| on the ticks where a command was in force."""
    rows = [
        np.subtract(m["velocity_ned_m_s"], m["command_velocity_ned_m_s"])
        for m in ticks
        if m.get("command_velocity_ned_m_s") is not None
    ]
    return np.linalg.norm(np.array(rows), axis=1) if rows else np.zeros(0)


def estimate_velocity_error(ticks: list[dict], truth: np.ndarray) -> dict:
    """||v - v_true||, the velocity the barrier flew on (the app's, after its consistency
    filter) against the simulator's truth interpolated at each tick (``truth`` rows
    ``t_s, north, east, down, v_north, v_east, v_down, ...`` on the same monotonic clock):
    rms, p99 and max, and the p99 of its horizontal part, in m/s. What
    ``cbf.obstacle_speed_margin_m_s`` is there to cover."""
    none = {"rms": None, "p99": None, "max": None, "horizontal_p99": None}
    if not ticks or truth.ndim != 2 or truth.shape[0] < 2 or not np.isfinite(truth[:, 0]).all():
        return none
    t = np.array([m["t_s"] for m in ticks], dtype=float)
    inside = (t >= truth[0, 0]) & (t <= truth[-1, 0])
    if not inside.any():
        return none
    v = np.array([m["velocity_ned_m_s"] for m in ticks], dtype=float)[inside]
    v_true = np.column_stack([np.interp(t[inside], truth[:, 0], truth[:, k]) for k in (4, 5, 6)])
    error = np.linalg.norm(v - v_true, axis=1)
    horizontal = np.linalg.norm((v - v_true)[:, :2], axis=1)
    return {
        "rms": float(np.sqrt(np.mean(error**2))),
        "p99": float(np.percentile(error, 99)),
        "max": float(error.max()),
        "horizontal_p99": float(np.percentile(horizontal, 99)),
    }


def speed_share(ticks: list[dict]) -> float | None:
    """How much of the commanded speed was flown: the velocity's component along the
    operator's command, summed over the ticks with a command of at least 0.1 m/s, over the
    commanded speed summed the same way (1: as fast as asked; a braking filter lowers it)."""
    along, asked = 0.0, 0.0
    for m in ticks:
        c = m.get("command_velocity_ned_m_s")
        if c is None:
            continue
        speed = math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2)
        if speed < 0.1:
            continue
        v = m["velocity_ned_m_s"]
        along += (v[0] * c[0] + v[1] * c[1] + v[2] * c[2]) / speed
        asked += speed
    return along / asked if asked > 0.0 else None


def summarize_log(control: list[dict], since_s: float = -math.inf) -> dict:
    ticks = flying_ticks(control, since_s)
    norms = intervention_norms(ticks)
    errors = velocity_errors(ticks)
    return {
        "ticks": len(ticks),
        "duration_s": (ticks[-1]["t_s"] - ticks[0]["t_s"]) if ticks else 0.0,
        "min_h1": _min([m.get("h1") for m in ticks]),
        "min_h2": _min([m.get("h2") for m in ticks]),
        "min_nu0": _min([m.get("nu0_min") for m in ticks]),
        "min_nu1": _min([m.get("nu1_min") for m in ticks]),
        "min_nu2": _min([m.get("nu2_min") for m in ticks]),
        "intervention_share": float(np.mean(norms > INTERVENTION_THRESHOLD)) if norms.size else 0.0,
        "intervention_norm": _percentiles(norms),
        "velocity_error_m_s": _percentiles(errors),
        "speed_share": speed_share(ticks),
        "compute_us": _percentiles(np.array([m.get("compute_us", 0.0) for m in ticks])),
        "relaxed_ticks": sum(1 for m in ticks if m.get("relaxed")),
        # A collision row given up (a sector's, or the barrier whole; docs/design.md, "The QP
        # and what happens when it cannot be solved").
        "collision_relaxed_ticks": sum(
            1 for m in ticks if any(r.startswith("collision_barrier") for r in m.get("relaxed", ()))
        ),
        # Ticks on which each row or group was given up, by its name (core/filter.py).
        "relaxed_ticks_by_row": dict(
            sorted(Counter(r for m in ticks for r in m.get("relaxed", ())).items())
        ),
        # The robust chain's delta_a as flown (docs/design.md, "One robust barrier").
        "accel_margin_m_s2": _percentiles(
            np.array([m.get("accel_margin_m_s2") or 0.0 for m in ticks])
        ),
    }
