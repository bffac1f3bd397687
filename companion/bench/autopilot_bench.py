"""``companion bench loop --autopilot mock --autopilot px4``: the app flying each autopilot,
side by side in one run, judged on the simulator's truth and measured on the wire.

For each autopilot: auto engage to 1.3 m (a wall of static points 3 m to the east keeps the
filter computing every tick), settle, then
  - hover for ``seconds``: per-axis std of the true position, and its drift (the distance
    between the mean true position over the first and the last 5 s);
  - the odometry-to-setpoint latency and the intervals on the wire (``wire_tap.py``), the
    loop's compute time, odometry gaps and predicted ticks (the app's own count), faults;
  - a 1 m/s step north for 6 s: the true velocity's rms error from 2 s after the step, and
    the app's estimate's (its flight log).
Both fly on the simulated LiDAR-inertial odometry the app forwards (sim/odometry_publisher.py)
as in the tests: PX4 SITL with its external-odometry profile (``sim/px4_sitl.py``), the mock
with its EKF on that odometry; ``px4-gps`` is PX4 SITL on SIH's GPS and magnetometer.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from ..flightlog.log import read_log
from ..sim.processes import AppProcess, MockPx4Process, free_udp_port, wait_until
from .common import machine_info, publish
from .wire_tap import WireTap

STEP_NED = [1.0, 0.0, 0.0]


def _side_wall() -> list[list[float]]:
    xs, zs = np.meshgrid(np.arange(-4.0, 10.01, 0.25), np.arange(-3.0, 0.01, 0.25))
    return np.column_stack((xs.ravel(), np.full(xs.size, 3.0), zs.ravel())).tolist()


def _start(kind: str, tmp: Path):
    if kind == "mock":
        return MockPx4Process(tmp, free_udp_port(), external_odometry=True)
    from ..sim.px4_sitl import Px4Sitl

    px4 = Px4Sitl(tmp / "px4", profile="gps" if kind == "px4-gps" else "external_odometry")
    try:
        px4.wait_started()
    except Exception:
        px4.stop()
        raise
    return px4


def _truth(target, seconds: float, app=None, ned=None) -> np.ndarray:
    rows, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        if ned is not None:
            app.velocity(ned)
        s = target.status()
        rows.append([time.monotonic(), *s["position_ned"], *s["velocity_ned"]])
        time.sleep(0.05)
    return np.array(rows)


def measure(kind: str, seconds: float, tmp: Path) -> dict:
    tmp.mkdir(parents=True, exist_ok=True)
    target = _start(kind, tmp)
    app = tap = None
    try:
        start = np.array(target.status()["position_ned"])
        offset = np.array([start[0], start[1], 0.0])
        wall = (np.array(_side_wall()) + offset).tolist()
        app = AppProcess(
            tmp,
            target.app_port,
            {
                **target.app_overrides,
                "cbf": {"obstacle_speed_margin_m_s": target.obstacle_speed_margin_m_s},
                "obstacles": {"static_points_ned": wall},
                "flight_log": {"directory": str(tmp / "log"), "min_free_mb": 20},
            },
        )
        wait_until(lambda: app.status()["state"] == "flying", 120, "the app to fly")
        wait_until(lambda: not app.status()["climbing"], 30, "the climb")
        time.sleep(5.0)
        try:
            tap = WireTap(target.app_port)
        except PermissionError:
            tap = None  # a packet socket needs root or CAP_NET_RAW
        app.request({"cmd": "loop_stats", "reset": True})
        hover = _truth(target, seconds)
        wire = tap.summary() if tap is not None else None
        loop = app.request({"cmd": "loop_stats"})
        status = app.status()
        step = _truth(target, 6.0, app, STEP_NED)
        _truth(target, 3.0, app, [0.0, 0.0, 0.0])
        faults = app.status()["fault"]
        app.stop()
        control = read_log(next((tmp / "log").glob("*.mcap")))["/control"]
    finally:
        if tap is not None:
            tap.close()
        if app is not None:
            app.stop()
        target.stop()
    P = hover[:, 1:4]
    n5 = max(1, int(5.0 / 0.05))
    settled = step[step[:, 0] >= step[0, 0] + 2.0, 4:7]
    ticks = [m for m in control if m["command_velocity_ned_m_s"] == STEP_NED]
    since = ticks[0]["t_s"] + 2.0 if ticks else np.inf
    est = np.array(
        [np.subtract(m["velocity_ned_m_s"], STEP_NED) for m in ticks if m["t_s"] > since]
    )
    return {
        "autopilot": kind,
        "hover_seconds": seconds,
        "hover_std_m": P.std(axis=0).tolist(),
        "hover_drift_m": float(np.linalg.norm(P[-n5:].mean(axis=0) - P[:n5].mean(axis=0))),
        "hover_true_altitude_m": float(-P[:, 2].mean() + start[2]),
        "step_true_rms_m_s": float(np.sqrt(np.mean(np.sum((settled - STEP_NED) ** 2, axis=1)))),
        "step_true_mean_m_s": settled.mean(axis=0).tolist(),
        "step_estimate_rms_m_s": float(np.sqrt(np.mean(np.sum(est**2, axis=1))))
        if est.size
        else None,
        "wire": wire,
        "compute_us": loop["compute_us"],
        "wake_latency_us": loop["lateness_us"],
        "to_send_us": loop["to_send_us"],
        "overruns": loop["overruns"],
        "odometry_gaps": status["odometry_gaps"],
        "odometry_longest_gap_s": status["odometry_longest_gap_s"],
        "predicted_ticks": status["predicted_ticks"],
        "fault": faults,
        "external_odometry": status.get("external_odometry"),
    }


def format_report(result: dict) -> str:
    def f(x, spec=".3f"):
        return "n/a" if x is None else format(x, spec)

    rows = result["autopilots"]
    lines = [
        "The app flying each autopilot (truth: the simulator's; latency: on the wire):",
        f"{'':>26} | " + " | ".join(f"{r['autopilot']:>16}" for r in rows),
    ]

    def row(name, fn):
        lines.append(f"{name:>26} | " + " | ".join(f"{fn(r):>16}" for r in rows))

    row("hover std m (N, E, D)", lambda r: "/".join(f"{x:.3f}" for x in r["hover_std_m"]))
    row("hover drift m", lambda r: f(r["hover_drift_m"]))
    row("hover true altitude m", lambda r: f(r["hover_true_altitude_m"], ".2f"))
    row("1 m/s step rms, truth", lambda r: f(r["step_true_rms_m_s"]))
    row("1 m/s step rms, estimate", lambda r: f(r["step_estimate_rms_m_s"]))

    def latency(r: dict) -> str:
        if r["wire"] is None:
            return "n/a"
        lat = r["wire"]["latency_ms"]
        return f"{f(lat['p50'], '.2f')}/{f(lat['p99'], '.2f')}"

    row("latency ms p50/p99", latency)
    row("odometry interval ms p50", lambda r: "n/a" if r["wire"] is None else
        f(r["wire"]["odometry_interval_ms"]["p50"], ".1f"))  # fmt: skip
    row("wake-up us p50/p99", lambda r: f"{f(r['wake_latency_us']['p50'], '.0f')}/"
        f"{f(r['wake_latency_us']['p99'], '.0f')}")  # fmt: skip
    row("tick start to send us p50/p99", lambda r: f"{f(r['to_send_us']['p50'], '.0f')}/"
        f"{f(r['to_send_us']['p99'], '.0f')}")  # fmt: skip
    row("compute us p50/p99", lambda r: f"{f(r['compute_us']['p50'], '.0f')}/"
        f"{f(r['compute_us']['p99'], '.0f')}")  # fmt: skip
    row("odometry gaps (longest s)", lambda r: f"{r['odometry_gaps']} "
        f"({f(r['odometry_longest_gap_s'], '.3f')})")  # fmt: skip
    row("predicted ticks", lambda r: str(r["predicted_ticks"]))
    row("overruns", lambda r: str(r["overruns"]))
    row("fault", lambda r: str(r["fault"]))
    return "\n".join(lines)


def main(autopilots: list[str], seconds: float, json_path: Path | None) -> dict:
    print(f"companion bench loop: autopilots {autopilots}, hover {seconds:g} s each")
    with tempfile.TemporaryDirectory() as tmp_dir:
        result = {
            "autopilots": [
                measure(kind, seconds, Path(tmp_dir) / f"{i}-{kind}")
                for i, kind in enumerate(autopilots)
            ]
        }
    result["machine"] = machine_info()
    publish(format_report(result), result, json_path)
    return result
