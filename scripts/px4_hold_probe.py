"""Where the app's hover and step error on PX4 SITL comes from, per config variant.

    .venv/bin/python scripts/px4_hold_probe.py [--hover-s 40] [--repeat 1] \
        VARIANT [VARIANT ...]

A VARIANT is ``NAME`` or ``NAME:section.key=value,section.key=value`` (values in YAML:
``base`` ``kv:controller.K_v=[10,10,9]``; ``PX4.NAME=value`` sets a PX4 parameter before
PX4's modules start); each flies a fresh PX4 SITL on the
external-odometry profile with the app and those config overrides, as ``companion bench
loop --autopilot px4`` does (auto engage to 1.3 m, settle 5 s, hover, a 1 m/s step north
for 6 s). Read from PX4's ULog, where the truth and EKF2's estimate share one clock: per
axis the true position's std, the estimate's std (what the controller holds) and the
estimate's error std (what no controller on it can remove), the drift, and on the step the
true and estimated velocity's rms error after 2 s. Variants interleave when repeated, so
that a busy machine biases them alike. A development tool behind docs/px4.md's tuning table.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from pyulog import ULog

from companion.bench.autopilot_bench import STEP_NED, _side_wall
from companion.sim.processes import AppProcess, wait_until
from companion.sim.px4_sitl import Px4Sitl

EXTRA_TOPICS = (
    "vehicle_visual_odometry", "vehicle_attitude", "vehicle_attitude_groundtruth",
    "estimator_aid_src_ev_vel", "estimator_aid_src_ev_pos", "sensor_combined",
)  # fmt: skip


def parse_variant(text: str) -> tuple[str, dict]:
    name, _, rest = text.partition(":")
    overrides: dict = {}
    for item in filter(None, rest.split(";") if ";" in rest else _split(rest)):
        key, value = item.split("=", 1)
        section, field = key.split(".", 1)
        # PX4.NAME=value: a PX4 parameter, set before PX4's modules start
        parsed = value if section == "PX4" else yaml.safe_load(value)
        overrides.setdefault(section, {})[field] = parsed
    return name, overrides


def _split(text: str) -> list[str]:
    """Split on the commas between items, not those inside a [list]."""
    items, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            items.append(cur)
            cur = ""
        else:
            cur += ch
    return [*items, cur] if cur else items


def fly(work: Path, overrides: dict, hover_s: float) -> tuple[Path, dict]:
    overrides = dict(overrides)
    px4_params = overrides.pop("PX4", {})
    px4 = Px4Sitl(work / "px4", extra_log_topics=EXTRA_TOPICS, start_params=px4_params)
    app = None
    try:
        px4.wait_started()
        start = np.array(px4.status()["position_ned"])
        wall = (np.array(_side_wall()) + np.array([start[0], start[1], 0.0])).tolist()
        config = {
            **px4.app_overrides,
            "cbf": {"obstacle_speed_margin_m_s": px4.obstacle_speed_margin_m_s},
            "obstacles": {"static_points_ned": wall},
            "flight_log": {"directory": str(work / "log"), "min_free_mb": 20},
        }
        for section, values in overrides.items():
            config[section] = {**config.get(section, {}), **values}
        app = AppProcess(work, px4.app_port, config)
        wait_until(lambda: app.status()["state"] == "flying", 120, "the app to fly")
        wait_until(lambda: not app.status()["climbing"], 30, "the climb")
        time.sleep(5.0)
        marks = {"hover": px4.truth.t_s}
        time.sleep(hover_s)
        marks["step"] = px4.truth.t_s
        end = time.monotonic() + 6.0
        while time.monotonic() < end:
            app.velocity(STEP_NED)
            time.sleep(0.05)
        marks["end"] = px4.truth.t_s
        app.velocity([0.0, 0.0, 0.0])
        time.sleep(2.0)
        fault = app.status()["fault"]
        if fault:
            raise RuntimeError(f"the app faulted: {fault}")
    finally:
        if app is not None:
            app.stop()
        px4.stop()
    return px4.ulogs()[-1], marks


def analyse(ulog_path: Path, marks: dict) -> dict:
    log = ULog(str(ulog_path))
    gt = log.get_dataset("vehicle_local_position_groundtruth").data
    est = log.get_dataset("vehicle_local_position").data
    t_gt, t = gt["timestamp"] / 1e6, est["timestamp"] / 1e6
    hover = (t >= marks["hover"]) & (t < marks["step"])
    step = (t >= marks["step"] + 2.0) & (t < marks["end"])
    out: dict = {"true_std_m": [], "estimate_std_m": [], "estimate_error_std_m": []}
    true_p, est_p = [], []
    for k in "xyz":
        true = np.interp(t[hover], t_gt, gt[k])
        true_p.append(true)
        est_p.append(est[k][hover])
        out["true_std_m"].append(float(true.std()))
        out["estimate_std_m"].append(float(est[k][hover].std()))
        out["estimate_error_std_m"].append(float((est[k][hover] - true).std()))
    P = np.column_stack(true_p)
    n5 = max(1, int(np.sum(t[hover] < t[hover][0] + 5.0)))
    out["drift_m"] = float(np.linalg.norm(P[-n5:].mean(axis=0) - P[:n5].mean(axis=0)))
    v_true = np.column_stack([np.interp(t[step], t_gt, gt[k]) for k in ("vx", "vy", "vz")])
    v_est = np.column_stack([est[k][step] for k in ("vx", "vy", "vz")])
    out["step_true_rms_m_s"] = float(np.sqrt(np.mean(np.sum((v_true - STEP_NED) ** 2, 1))))
    out["step_estimate_rms_m_s"] = float(np.sqrt(np.mean(np.sum((v_est - STEP_NED) ** 2, 1))))
    out["step_true_mean_m_s"] = v_true.mean(axis=0).tolist()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="+")
    parser.add_argument("--hover-s", type=float, default=40.0)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", type=Path, default=Path("bench-results/px4_hold_probe.json"))
    parser.add_argument("--keep", type=Path, default=None, help="copy each ULog here")
    args = parser.parse_args()
    variants = [parse_variant(v) for v in args.variants]
    results: list[dict] = []
    for r in range(args.repeat):
        for name, overrides in variants:
            work = Path(tempfile.mkdtemp(prefix=f"hold-probe-{name}-"))
            try:
                row = {"variant": name, "run": r, "overrides": overrides}
                ulog, marks = fly(work, overrides, args.hover_s)
                row.update(analyse(ulog, marks), marks=marks)
                if args.keep is not None:
                    args.keep.mkdir(parents=True, exist_ok=True)
                    shutil.copy(ulog, args.keep / f"{name}-{r}.ulg")
                    for mcap in (work / "log").glob("*.mcap"):
                        shutil.copy(mcap, args.keep / f"{name}-{r}.mcap")
            except Exception as exc:  # a variant that does not fly is a row saying so
                row["error"] = f"{type(exc).__name__}: {exc}"
            finally:
                shutil.rmtree(work, ignore_errors=True)
            results.append(row)
            print(_row(row), flush=True)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=1))
    return 0


def _row(r: dict) -> str:
    if "error" in r:
        return f"{r['variant']:<14} run {r['run']}: {r['error']}"

    def v3(x):
        return "/".join(f"{a:.3f}" for a in x)

    return (
        f"{r['variant']:<14} true std {v3(r['true_std_m'])}  est std {v3(r['estimate_std_m'])}  "
        f"est err {v3(r['estimate_error_std_m'])}  drift {r['drift_m']:.3f}  "
        f"step truth {r['step_true_rms_m_s']:.3f} est {r['step_estimate_rms_m_s']:.3f}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
