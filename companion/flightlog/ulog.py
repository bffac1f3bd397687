"""PX4's ULog flight logs (through pyulog): the rate loop's setpoints and the body's rates."""

from __future__ import annotations

from pathlib import Path

import numpy as np

AXES = ("roll", "pitch", "yaw")


class RateLoopLogError(ValueError):
    """The log does not hold what the rate loop's fit needs."""


def read_rate_loop(path: Path) -> dict[str, tuple[np.ndarray, ...]]:
    """Per axis: (setpoint times s, setpoint rad/s, measured times s, measured rad/s), from
    ``vehicle_rates_setpoint`` and ``vehicle_angular_velocity`` (its sample times)."""
    from pyulog import ULog

    try:
        ulog = ULog(str(path), ["vehicle_rates_setpoint", "vehicle_angular_velocity"])
    except Exception as exc:  # pyulog raises bare exceptions on corrupt files
        raise RateLoopLogError(f"not a readable ULog ({exc})") from exc
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    missing = {"vehicle_rates_setpoint", "vehicle_angular_velocity"} - topics.keys()
    if missing:
        raise RateLoopLogError(
            f"the log has no {', '.join(sorted(missing))} (PX4 logs both by default; "
            "a custom logger_topics.txt must list them)"
        )
    sp, rates = topics["vehicle_rates_setpoint"], topics["vehicle_angular_velocity"]
    sp_t = sp["timestamp"] * 1e-6
    rate_t = rates.get("timestamp_sample", rates["timestamp"]) * 1e-6
    return {
        axis: (sp_t, np.asarray(sp[axis], float), rate_t, np.asarray(rates[f"xyz[{i}]"], float))
        for i, axis in enumerate(AXES)
    }
