"""Fly a scenario (or a generated world) in fast mode and print, at each scan the map hands
on, the true distance to the scene beside the map's own nearest point: is a close run the
map's (a surface mapped late or too far) or the barrier's (the map right, the vehicle let in)?

    python scripts/map_vs_truth.py SCENARIO_OR_YAML [--below M]
    python scripts/map_vs_truth.py --world SEED [--below M]

Columns: scan count, true distance from the vehicle to the scene, distance to the map's
nearest handed-on point, and how far the map's nearest point is from the scene's true
nearest point (0 when the map holds the surface where it is). Rows are the scans within
``--below`` (default 0.7 m) of a surface, after the take-off (scan 40 on).
"""

from __future__ import annotations

import argparse
import sys
import tempfile

import numpy as np

from companion.perception import voxel_map
from companion.sim import fast
from companion.sim.scenario import load_scenario
from companion.sim.scene import Scene
from companion.sim.worlds import generate_world


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?")
    parser.add_argument("--world", type=int, help="a generated world's seed")
    parser.add_argument("--below", type=float, default=0.7)
    args = parser.parse_args(argv)
    if (args.world is None) == (args.scenario is None):
        parser.error("give a scenario or --world SEED")
    scenario = (
        generate_world(args.world) if args.world is not None else load_scenario(args.scenario)
    )
    scene = Scene(scenario.scene, threads=1)
    rows: list[tuple[int, float, float, float]] = []
    handed_on = voxel_map.VoxelMap.occupied_surface

    def recording(self, toward_ned=None):
        points = handed_on(self, toward_ned)
        if toward_ned is not None and len(points):
            here = np.asarray(toward_ned, dtype=float)
            true_nearest = scene.closest_point(here)
            rows.append((
                self.scans,
                float(scene.distance(here[None])[0]),
                float(np.min(np.linalg.norm(points - here, axis=1))),
                float(np.min(np.linalg.norm(points - true_nearest, axis=1))),
            ))  # fmt: skip
        return points

    voxel_map.VoxelMap.occupied_surface = recording
    with tempfile.TemporaryDirectory() as out:
        result = fast.run_fast(scenario, out, True)
    print(f"{scenario.name}: {result['verdict']}, min distance {result['min_distance_m']:.3f} m")
    print("scan  truth_m  map_m  map_to_true_nearest_m")
    for scan, truth_m, map_m, off_m in rows:
        if scan >= 40 and truth_m < args.below:
            print(f"{scan:4d}  {truth_m:7.3f}  {map_m:5.3f}  {off_m:8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
