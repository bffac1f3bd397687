"""``companion bench perception``: the scan pipeline per 65,536-point OS0-64 scan.

Stages, timed separately on the same scans: CDR decode, sensor-to-world transform, voxel-map
update (Open3D downsampling, evidence, free-space clearing), nearest-400 query; and the total.
Scans come from the simulated LiDAR flying past walls and pillars.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..mapping.pointcloud import CloudFilter, decode_pointcloud2, encode_pointcloud2
from ..mapping.transform import Extrinsics, sensor_to_world
from ..mapping.voxel_map import VoxelMap
from ..sim.lidar import LidarModel, SimulatedLidar
from ..sim.scene import Scene
from .common import machine_info, publish

TARGET_TOTAL_MS = 15.0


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
    return "\n".join(lines)


def main(scans: int, json_path: Path | None) -> dict:
    print(f"companion bench perception: {scans} simulated OS0-64 scans")
    result = run(scans)
    result["machine"] = machine_info()
    publish(format_report(result), result, json_path)
    return result
