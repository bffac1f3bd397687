"""Fly a scenario (or a campaign draw) in fast mode and keep every filter call's inputs and
result between two simulated times, for replaying a bad moment tick by tick.

    python scripts/capture_filter_inputs.py SCENARIO_OR_YAML T0_S T1_S OUT.pkl

The pickle is a list of dicts: t (simulated s), state, u_ref, obstacles (ObstacleSet), dt,
margin, disturbance and the FilterResult. Replay one with ``SafetyFilter.step``.
"""

from __future__ import annotations

import pickle
import sys

import numpy as np

from companion.core.filter import SafetyFilter
from companion.sim import fast
from companion.sim.scenario import load_scenario


def main(argv: list[str]) -> int:
    name, t0, t1, out = argv[0], float(argv[1]), float(argv[2]), argv[3]
    clock: list[list[float]] = []
    records: list[dict] = []
    step, init = SafetyFilter.step, fast.SimLink.__init__

    def recording_step(self, state, u_ref, obstacles, dt_s, margin=0.0, disturbance=None):
        result = step(self, state, u_ref, obstacles, dt_s, margin, disturbance)
        t = clock[0][0] if clock else float("nan")
        if t0 <= t <= t1:
            records.append({"t": t, "state": state, "u_ref": np.array(u_ref),
                            "obstacles": obstacles, "dt": dt_s, "margin": margin,
                            "disturbance": disturbance, "result": result})  # fmt: skip
        return result

    def recording_init(self, scenario, sim_clock, *args, **kwargs):
        clock.append(sim_clock)
        init(self, scenario, sim_clock, *args, **kwargs)

    SafetyFilter.step, fast.SimLink.__init__ = recording_step, recording_init
    summary = fast.run_fast(load_scenario(name), None, True)
    with open(out, "wb") as f:
        pickle.dump(records, f)
    print(f"{len(records)} ticks kept; min distance {summary['min_distance_m']:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
