"""``companion bench cbf``: Table I of the paper on this machine, plus the full filter step.

For each obstacle count N it times, interleaved round by round so that all variants share the
machine's noise:
  - composition: h1, Lf h1, Lg h1 of the numpy core on a prepared ObstacleSet (what the loop
    runs at 100 Hz; the set is prepared once per map update at 10 Hz),
  - composition from a raw (N, 3) array (validation + preparation included),
  - the full step: reference controller + composite CBF + QP (23), with the QP active (the
    vehicle flies at the obstacles) and inactive (u_ref already safe),
  - the same composition and full step with six sector rows (``cbf.sectors: 6``, the app's
    default: ``core/cbf.py``, ``sector_cbfs``),
  - PyTorch analytic and autograd compositions (when torch is installed), as in the paper.
Reports median and p99 per call and the ratios; writes everything to JSON.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..core.cbf import CBFWorkspace, composite_cbf, sector_cbfs
from ..core.controller import Reference, reference_control
from ..core.filter import SafetyFilter
from ..core.model import VehicleState
from ..core.obstacles import ObstacleSet
from ..core.params import CBFParams, ControllerGains, FilterParams
from . import torch_cbf
from .common import machine_info, publish

DEFAULT_SIZES = (10, 100, 400, 1_000, 5_000, 10_000, 65_536)
TARGETS_US = {
    ("composition", 400): 20.0,
    ("composition", 10_000): 200.0,
    ("full_step_active", 400): 150.0,
}
MIN_TORCH_RATIO = 2.5


@dataclass
class Series:
    name: str
    samples_ns: list[int] = field(default_factory=list)

    def median_us(self) -> float:
        return float(np.median(self.samples_ns)) / 1e3

    def p99_us(self) -> float:
        return float(np.percentile(self.samples_ns, 99)) / 1e3


def _scene(n: int, seed: int) -> tuple[VehicleState, np.ndarray]:
    """A vehicle at 2.5 m/s towards a cloud of N points 1.5-6 m ahead (the filter acts)."""
    rng = np.random.default_rng(seed)
    points = np.column_stack(
        (rng.uniform(1.5, 6.0, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-4.3, 1.7, n))
    )
    points += np.array([0.0, 0.0, -1.3])
    state = VehicleState(
        np.array([0.0, 0.0, -1.3]), np.array([2.5, 0.2, 0.1]), np.eye(3), 2.58 * 9.81
    )
    return state, points


def _reference_loop() -> int:
    """A fixed pure-Python workload timed with the rest: how fast the machine was meanwhile."""
    total = 0
    for k in range(300):
        total += k
    return total


def _calls_for(n: int, quick: bool) -> int:
    base = 3000 if n <= 1000 else (1000 if n <= 10_000 else 250)
    return max(50, base // 10) if quick else base


def _variants(n: int, use_torch: bool) -> tuple[dict[str, Callable[[], object]], dict]:
    """The timed callables for N obstacles, and facts about the scene they run in."""
    params = CBFParams()
    gains = ControllerGains()
    fparams = FilterParams()
    state, points = _scene(n, seed=n)
    obstacles = ObstacleSet.from_points(points)
    far = ObstacleSet.from_points(points + np.array([40.0, 0.0, 0.0]))
    ws = CBFWorkspace()
    params6 = replace(params, sectors=6)  # the app's default: a row per sector
    safety = SafetyFilter(params, fparams)
    safety6 = SafetyFilter(params6, fparams)
    safety_far = SafetyFilter(params, fparams)
    reference = Reference(velocity_ned=np.array([2.5, 0.2, 0.1]))
    x, v, R, T = state.position_ned, state.velocity_ned, state.R_body_to_ned, state.thrust_n

    def full_step(filt: SafetyFilter, obs: ObstacleSet) -> object:
        u_ref = reference_control(state, reference, gains, params.mass, params.g).u_ref
        return filt.step(state, u_ref, obs, 0.01)

    variants: dict[str, Callable[[], object]] = {
        "reference_loop": _reference_loop,
        "composition": lambda: composite_cbf(x, v, R, T, obstacles, params, ws),
        "composition_raw_array": lambda: composite_cbf(x, v, R, T, points, params),
        "full_step_active": lambda: full_step(safety, obstacles),
        "full_step_inactive": lambda: full_step(safety_far, far),
        "sectors_composition": lambda: sector_cbfs(x, v, R, T, obstacles, params6, ws),
        "sectors_full_step_active": lambda: full_step(safety6, obstacles),
    }
    if use_torch:
        tcbf = torch_cbf.TorchCompositeCBF(points, params)
        variants["torch_analytic"] = lambda: tcbf.analytic(x, v, R, T)
        variants["torch_autograd"] = lambda: tcbf.autograd(x, v, R, T)
    active = full_step(SafetyFilter(params, fparams), obstacles)
    inactive = full_step(SafetyFilter(params, fparams), far)
    facts = {
        "qp_on_status": active.solver_status,  # type: ignore[attr-defined]
        "qp_on_active": list(active.active),  # type: ignore[attr-defined]
        "qp_off_status": inactive.solver_status,  # type: ignore[attr-defined]
    }
    return variants, facts


def run_sizes(
    sizes: tuple[int, ...], quick: bool, use_torch: bool, progress: Callable[[str], None]
) -> dict:
    have_torch = use_torch and torch_cbf.available()
    rows = []
    perf = time.perf_counter_ns
    for n in sizes:
        variants, facts = _variants(n, have_torch)
        series = {name: Series(name) for name in variants}
        calls = _calls_for(n, quick)
        rounds = 10
        per_round = max(1, calls // rounds)
        for fn in variants.values():  # warm-up (allocations, caches, torch dispatch)
            for _ in range(5):
                fn()
        for _ in range(rounds):
            for name, fn in variants.items():
                samples = series[name].samples_ns
                # A collection inside a timed call would be charged to whichever variant ran.
                gc.collect()
                gc.disable()
                try:
                    fn()  # untimed: the first call after another variant runs on cold caches
                    for _ in range(per_round):
                        t0 = perf()
                        fn()
                        samples.append(perf() - t0)
                finally:
                    gc.enable()
        row: dict = {"n": n, "calls": per_round * rounds, **facts}
        for name, s in series.items():
            row[name] = {"median_us": s.median_us(), "p99_us": s.p99_us()}
        if have_torch:
            base = row["composition"]["median_us"]
            row["ratio_torch_analytic"] = row["torch_analytic"]["median_us"] / base
            row["ratio_torch_autograd"] = row["torch_autograd"]["median_us"] / base
        rows.append(row)
        progress(f"  N={n:>6}: composition {row['composition']['median_us']:.1f} us median")
    return {"rows": rows, "torch": have_torch}


def format_table(result: dict) -> str:
    rows = result["rows"]
    cols = [
        ("composition", "compose"),
        ("composition_raw_array", "compose(raw)"),
        ("full_step_active", "step(QP on)"),
        ("full_step_inactive", "step(QP off)"),
        ("sectors_composition", "6 rows compose"),
        ("sectors_full_step_active", "6 rows step(on)"),
    ]
    if result["torch"]:
        cols += [("torch_analytic", "torch analyt"), ("torch_autograd", "torch autogr")]
    header = f"{'N':>7} | " + " | ".join(f"{label:>17}" for _, label in cols)
    if result["torch"]:
        header += " | torch/np (analyt, autogr)"
    lines = [
        "Composite CBF and safety-filter step, microseconds per call: median / p99",
        header,
        "-" * len(header),
    ]
    for row in rows:
        cells = [f"{row[key]['median_us']:>8.1f} /{row[key]['p99_us']:>7.1f}" for key, _ in cols]
        line = f"{row['n']:>7} | " + " | ".join(cells)
        if result["torch"]:
            line += f" | {row['ratio_torch_analytic']:>6.1f}x, {row['ratio_torch_autograd']:>6.1f}x"
        lines.append(line)
    lines.append("")
    refs = ", ".join(f"{row['reference_loop']['median_us']:.1f}" for row in rows)
    lines.append(
        f"Machine speed reference (fixed pure-Python loop, same rounds), median us per N: {refs}"
    )
    lines.append("")
    lines.extend(target_report(result))
    return "\n".join(lines)


def target_report(result: dict) -> list[str]:
    by_n = {row["n"]: row for row in result["rows"]}
    lines = ["Targets (median):"]
    for (key, n), limit in TARGETS_US.items():
        if n in by_n:
            got = by_n[n][key]["median_us"]
            verdict = "met" if got <= limit else "MISSED"
            lines.append(f"  {key} at N={n}: {got:.1f} us <= {limit:.0f} us: {verdict}")
    if result["torch"]:
        worst = min(
            min(row["ratio_torch_analytic"], row["ratio_torch_autograd"]) for row in result["rows"]
        )
        verdict = "met" if worst >= MIN_TORCH_RATIO else "MISSED"
        lines.append(
            f"  numpy vs torch, smallest ratio over N: {worst:.1f}x >= {MIN_TORCH_RATIO}x: "
            f"{verdict}"
        )
    else:
        lines.append("  torch comparison skipped: PyTorch not installed (pip install torch)")
    return lines


def main(
    sizes: tuple[int, ...],
    quick: bool,
    use_torch: bool,
    json_path: Path | None,
    torch_threads: int = 1,
) -> dict:
    print(f"companion bench cbf: N = {', '.join(map(str, sizes))}{' (quick)' if quick else ''}")
    if use_torch and torch_cbf.available():
        # The numpy core runs on one thread; torch's extra intra-op threads would spin on the
        # second core and preempt everything else timed in the same run.
        torch_cbf.set_threads(torch_threads)
    result = run_sizes(sizes, quick, use_torch, progress=print)
    result["machine"] = machine_info()
    publish(format_table(result), result, json_path)
    return result
