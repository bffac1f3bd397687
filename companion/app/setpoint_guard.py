"""The last check before a setpoint leaves the app for PX4: finite, and within what PX4 can
fly. Whatever went wrong upstream (a solver's NaN, a bug, a state the checks let through),
what reaches the autopilot is a setpoint it can act on.

- Body rates beyond ``RATE_LIMIT_RAD_S`` (10 rad/s, well past PX4's own ``MC_ROLLRATE_MAX``
  of 220 deg/s, which its rate controller saturates at anyway) are clipped; the filter's
  answers in flight stay below 8 rad/s (``filter.max_rate_rad_s``), so this binds only on a
  fault.
- The throttle is clipped to [0, 1].
- A non-finite rate or throttle is replaced by level, zero rates at the hover throttle, and
  reported: the app raises a fault on it (Hold).
"""

from __future__ import annotations

import math

import numpy as np

RATE_LIMIT_RAD_S = 10.0


def guard_setpoint(
    rates_frd_rad_s: np.ndarray, throttle: float, hover_throttle: float
) -> tuple[np.ndarray, float, str | None]:
    """(rates, throttle, problem): what may be sent, and why it differs if it must."""
    rates = np.asarray(rates_frd_rad_s, dtype=float)
    if not (np.isfinite(rates).all() and math.isfinite(throttle)):
        problem = f"non-finite setpoint (rates {rates.tolist()}, throttle {throttle})"
        return np.zeros(3), min(max(hover_throttle, 0.0), 1.0), problem
    clipped = np.clip(rates, -RATE_LIMIT_RAD_S, RATE_LIMIT_RAD_S)
    return clipped, min(max(float(throttle), 0.0), 1.0), None
