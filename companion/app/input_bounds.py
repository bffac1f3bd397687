"""The QP's rate bounds from PX4's own limits (docs/design.md, "Input bounds that keep
feasibility"): ``MC_ROLLRATE_MAX``, ``MC_PITCHRATE_MAX`` and ``MC_YAWRATE_MAX`` (deg/s, read
at connection), unless the config sets ``filter.rate_limit_rad_s`` itself. What these rows cost
the collision rows is derived in ``core/braking.py``; when they still conflict (a map that
changed under the vehicle), they are the first rows given up, and every summary counts it."""

from __future__ import annotations

import dataclasses
import logging
import math

log = logging.getLogger("companion.app")

RATE_LIMIT_PARAMETERS = ("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX")  # deg/s


def rate_limits_rad_s(values_deg_s: dict[str, float | None]) -> tuple[float, float, float] | None:
    """Roll, pitch and yaw rate limits from PX4's parameters, or None unless all three are
    given, finite and positive."""
    limits = [values_deg_s.get(name) for name in RATE_LIMIT_PARAMETERS]
    if any(v is None or not math.isfinite(v) or v <= 0.0 for v in limits):
        return None
    roll, pitch, yaw = (math.radians(v) for v in limits)
    return roll, pitch, yaw


def apply_px4_rate_limits(app, values_deg_s: dict[str, float | None]) -> None:
    """Bound the filter's body rates by PX4's limits (the config's own bounds win)."""
    configured = app.settings.filter.rate_limit_rad_s
    if configured is not None:
        log.info("event=rate_limits source=config rad_s=%s", list(configured))
        return
    limits = rate_limits_rad_s(values_deg_s)
    if limits is None:
        log.warning("event=rate_limits source=none px4=%s (the QP has no rate bounds)",
                    values_deg_s)  # fmt: skip
        return
    app.filter.params = dataclasses.replace(app.filter.params, rate_limit_rad_s=limits)
    log.info("event=rate_limits source=px4 roll=%.3f pitch=%.3f yaw=%.3f rad_s", *limits)
