"""How far PX4's EKF is from SIH's truth in PX4's own Hold (no companion involved).

    .venv/bin/python scripts/px4_ekf_probe.py TAG [PARAM=VALUE ...]

Starts PX4 SITL (``Px4Sitl``), takes off with ``commander takeoff`` to 3 m, holds 75 s, then
reads the ULog (pyulog): per axis the true and estimated std and the estimate's error, the
velocity error, the heading error, and the GPS's own error (its std and how fast it
decorrelates). PARAM=VALUE pairs are set at the end of PX4's startup (EKF2_* tuning).
A development tool for the docs/px4.md, "Flying PX4" figures; the product never runs it.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pyulog import ULog

from companion.sim.px4_sitl import Px4Sitl

EXTRA_TOPICS = ("vehicle_attitude", "vehicle_attitude_groundtruth", "sensor_gps")


def _yaw_deg(q: list[np.ndarray]) -> np.ndarray:
    return np.degrees(np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2)))


def fly(work: Path, params: dict[str, str]) -> Path:
    px4 = Px4Sitl(work, params=params, extra_log_topics=EXTRA_TOPICS)
    try:
        px4.wait_started()
        end = time.monotonic() + 60.0
        while "Ready for takeoff" not in px4.log() and time.monotonic() < end:
            time.sleep(0.5)
        px4.shell("param", "set", "MIS_TAKEOFF_ALT", "3")
        px4.shell("commander", "takeoff")
        time.sleep(75.0)
    finally:
        px4.stop()
    return px4.ulogs()[-1]


def report(ulog_path: Path) -> None:
    log = ULog(str(ulog_path))
    data = {name: log.get_dataset(name).data for name in (
        "vehicle_local_position_groundtruth", "vehicle_local_position", "vehicle_attitude",
        "vehicle_attitude_groundtruth", "sensor_gps")}  # fmt: skip
    gt, est = data["vehicle_local_position_groundtruth"], data["vehicle_local_position"]
    t_gt, t = gt["timestamp"] / 1e6, est["timestamp"] / 1e6
    flying = t[np.argmax(-est["z"] > 2.0)]
    window = (t > flying + 10) & (t < flying + 70)
    for k in "xyz":
        true = np.interp(t[window], t_gt, gt[k])
        error = est[k][window] - true
        print(f"{k}: true std {true.std():.3f} m, estimate std {est[k][window].std():.3f} m, "
              f"estimate - truth mean {error.mean():+.3f} std {error.std():.3f} m")  # fmt: skip
    for k in ("vx", "vy", "vz"):
        error = est[k][window] - np.interp(t[window], t_gt, gt[k])
        print(f"{k}: estimate - truth rms {np.sqrt(np.mean(error**2)):.3f} m/s")
    att, attg = data["vehicle_attitude"], data["vehicle_attitude_groundtruth"]
    ta = att["timestamp"] / 1e6
    aw = (ta > flying + 10) & (ta < flying + 70)
    q_est = [att[f"q[{i}]"][aw] for i in range(4)]
    q_true = [np.interp(ta[aw], attg["timestamp"] / 1e6, attg[f"q[{i}]"]) for i in range(4)]
    heading = (_yaw_deg(q_est) - _yaw_deg(q_true) + 180) % 360 - 180
    print(f"heading: estimate - truth mean {heading.mean():+.2f} deg, max |.| "
          f"{np.abs(heading).max():.2f}")  # fmt: skip
    gps = data["sensor_gps"]
    tg = gps["timestamp_sample"] / 1e6
    lat0, r_earth = float(gt["ref_lat"][-1]), 6371000.0
    north = np.radians(gps["latitude_deg"] - lat0) * r_earth
    gw = (tg > flying + 10) & (tg < flying + 70)
    error = (north - np.interp(tg, t_gt, gt["x"]))[gw]
    lag1 = np.corrcoef(error[:-1], error[1:])[0, 1]
    blocks = [error[i : i + 80].mean() for i in range(0, len(error) - 80, 80)]
    print(f"GPS north: error std {error.std():.3f} m, correlation at one sample {lag1:.2f}, "
          f"std of 10 s means {np.std(blocks):.3f} m")  # fmt: skip


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    params = dict(arg.split("=", 1) for arg in sys.argv[2:])
    work = Path(tempfile.mkdtemp(prefix=f"ekf-probe-{sys.argv[1]}-"))
    try:
        report(fly(work, params))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
