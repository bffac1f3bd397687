"""``companion bench perception``: the scan pipeline per 65,536-point OS0-64 scan.

Stages, timed separately on the same scans: CDR decode, sensor-to-world transform, voxel-map
update (Open3D downsampling, evidence, free-space clearing), nearest-400 query; and the total.
Scans come from the simulated LiDAR flying past walls and pillars.

Then the control loop's timing while clouds stream at 10 Hz, in one run and side by side: the
app against the mocked PX4 without clouds, with clouds, and with clouds under SCHED_FIFO (the
app, and the mock one step below it, as PX4 runs on a processor of its own). The loop is
measured on the wire at the mock (see ``bench loop``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ..perception.pointcloud import CloudFilter, decode_pointcloud2, encode_pointcloud2
from ..perception.transform import Extrinsics, sensor_to_world
from ..perception.voxel_map import VoxelMap
from ..sim.lidar import LidarModel, SimulatedLidar
from ..sim.scene import Scene
from .common import machine_info, publish

TARGET_TOTAL_MS = 15.0
TARGET_PERIOD_ERROR_P99_MS = 1.0
LOOP_RATE_HZ = 100.0
REALTIME_PRIORITY = 20


def realtime_available() -> bool:
    """Whether this user may use SCHED_FIFO (root or CAP_SYS_NICE); leaves the policy as it was."""
    try:
        before = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (OSError, AttributeError):
        return False
    with contextlib.suppress(OSError):
        os.sched_setscheduler(0, before[0], before[1])
    return True


def run_loop(seconds: float) -> list[dict]:
    from .loop_bench import measure_rate

    cases = [("no clouds", False, None), ("clouds 10 Hz", True, None)]
    if realtime_available():
        cases.append(("clouds 10 Hz, SCHED_FIFO", True, REALTIME_PRIORITY))
    rows = []
    with tempfile.TemporaryDirectory() as tmp_dir:
        for k, (label, clouds, priority) in enumerate(cases):
            print(f"  loop at {LOOP_RATE_HZ:g} Hz: {label} ...", flush=True)
            sub = Path(tmp_dir) / f"case{k}"
            sub.mkdir()
            r = measure_rate(
                LOOP_RATE_HZ, seconds, sub, realtime_priority=priority, with_clouds=clouds
            )
            rows.append({"case": label, **r})
    return rows


def _scene() -> Scene:
    objects = [{"type": "plane", "z": 0.0}]
    for k in range(8):
        objects.append(
            {
                "type": "cylinder",
                "center": [2.0 + 2 * k, (-1) ** k * 2.0, -2.0],
                "radius": 0.3,
                "height": 4.0,
            }
        )
    objects.append({"type": "box", "center": [10.0, 5.0, -1.5], "size": [20.0, 0.3, 3.0]})
    objects.append({"type": "box", "center": [10.0, -5.0, -1.5], "size": [20.0, 0.3, 3.0]})
    return Scene(objects)


def run(scans: int) -> dict:
    lidar = SimulatedLidar(_scene(), LidarModel())
    payloads, poses = [], []
    for k in range(scans):
        position = np.array([0.1 * k, 0.0, -1.3])
        payloads.append(encode_pointcloud2(lidar.scan(position, np.eye(3)), 0.1 * k, "s", 64))
        poses.append(position)
    vmap = VoxelMap()
    f = CloudFilter()
    ext = Extrinsics.identity()
    stages: dict[str, list[float]] = {
        k: [] for k in ("decode", "transform", "map_update", "nearest", "total")
    }
    for payload, position in zip(payloads, poses, strict=True):
        t0 = time.perf_counter()
        cloud = decode_pointcloud2(payload, f)
        t1 = time.perf_counter()
        world = sensor_to_world(cloud.points_sensor, ext, position, np.eye(3))
        t2 = time.perf_counter()
        vmap.integrate(world, position, np.eye(3), cloud.ranges_m, cloud.points_image)
        t3 = time.perf_counter()
        vmap.nearest(position, 400)
        t4 = time.perf_counter()
        for name, dt in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0), strict=True):
            stages[name].append(dt * 1e3)
    skip = min(3, scans - 1)  # the first scans warm Open3D up
    return {
        "points_per_scan": 64 * 1024,
        "scans": scans,
        "occupied_voxels": int(vmap.occupied_centers().shape[0]),
        "stages_ms": {
            name: {"p50": float(np.median(v[skip:])), "p99": float(np.percentile(v[skip:], 99))}
            for name, v in stages.items()
        },
    }


def format_report(result: dict) -> str:
    lines = [
        f"Scan pipeline, {result['points_per_scan']} points per scan, "
        f"{result['scans']} scans (milliseconds):",
        f"{'stage':>12} | {'p50':>7} | {'p99':>7}",
    ]
    for name, v in result["stages_ms"].items():
        lines.append(f"{name:>12} | {v['p50']:>7.2f} | {v['p99']:>7.2f}")
    total = result["stages_ms"]["total"]["p50"]
    verdict = "met" if total <= TARGET_TOTAL_MS else "MISSED"
    lines += ["", f"Target: total <= {TARGET_TOTAL_MS:.0f} ms median: {total:.1f} ms: {verdict}"]
    rows = result.get("loop") or []
    if rows:
        lines += [
            "",
            f"Control loop at {LOOP_RATE_HZ:g} Hz on the wire (ms), same run:",
            f"{'case':>26} | {'period err p50/p99':>18} | {'latency p50/p99':>15} | "
            f"{'lateness p99':>12} | clouds",
        ]
        for r in rows:
            per, lat = r["period_error_ms"], r["latency_ms"]
            late_ms = r["lateness_us"]["p99"] / 1e3
            lines.append(
                f"{r['case']:>26} | {per['p50']:>7.2f} /{per['p99']:>8.2f} | "
                f"{lat['p50']:>6.2f} /{lat['p99']:>6.2f} | {late_ms:>12.2f} | {r['clouds'] or 0}"
            )
        lines.append("")
        for r in rows[1:]:
            p99 = r["period_error_ms"]["p99"]
            ok = "met" if p99 <= TARGET_PERIOD_ERROR_P99_MS else "MISSED"
            lines.append(
                f"Target: period error p99 <= {TARGET_PERIOD_ERROR_P99_MS:g} ms, {r['case']}: "
                f"{p99:.2f} ms: {ok}"
            )
        if len(rows) < 3:
            lines.append("SCHED_FIFO row skipped: this user may not use real-time scheduling.")
    return "\n".join(lines)


def main(scans: int, json_path: Path | None, loop_seconds: float = 15.0) -> dict:
    print(f"companion bench perception: {scans} simulated OS0-64 scans")
    result = run(scans)
    result["loop"] = run_loop(loop_seconds) if loop_seconds > 0 else []
    result["machine"] = machine_info()
    publish(format_report(result), result, json_path)
    return result
