"""How long a vehicle takes to follow a body-rate setpoint, from its own flight log.

``px4.actuation_lag_s`` (core/actuation_delay.py) is the dead time the filter predicts over.
It belongs to the airframe and PX4's rate tuning, not to this app, so it is measured: PX4's
ULog holds the rate setpoints its rate controller was given (``vehicle_rates_setpoint``,
whoever gave them: this app in Offboard, or PX4's own attitude loop in Position mode) and the
body's filtered rates (``vehicle_angular_velocity``). Each axis is fitted with a first-order
lag after a dead time,

    omega(s) / omega_sp(s) = exp(-s d) / (1 + s tau),

by least squares over a grid of ``(d, tau)`` (the setpoint held between its samples, both on
a 4 ms grid). The filter's prediction approximates that as one dead time

    L = d + tau / 2,

which is what closed-loop runs on a simulated clock preferred (the forest's dive against a
mock with d = 0.05 s, tau = 0.04 s held eps with L = 0.05-0.07 s and broke it with 0 and with
0.09 s; docs/px4.md, "Actuation lag"). Roll and pitch tilt the thrust, which is what the filter
brakes with: the larger of their two L is the recommendation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

GRID_S = 0.004
DEAD_TIMES_S = np.arange(0.0, 0.2001, GRID_S)
LAGS_S = np.array([0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1, 0.13, 0.16, 0.2])
MIN_SETPOINT_RMS_RAD_S = 0.02  # below this an axis was not excited enough to tell


@dataclass(frozen=True)
class AxisFit:
    axis: str
    dead_time_s: float
    lag_s: float
    fit_rms_rad_s: float
    setpoint_rms_rad_s: float
    samples: int

    @property
    def excited(self) -> bool:
        return self.setpoint_rms_rad_s >= MIN_SETPOINT_RMS_RAD_S

    @property
    def actuation_lag_s(self) -> float:
        return self.dead_time_s + 0.5 * self.lag_s


def first_order(u: np.ndarray, lag_s: float, dt_s: float) -> np.ndarray:
    """``u`` through ``1 / (1 + s tau)``, exactly discretised for a held input."""
    a = math.exp(-dt_s / lag_s)
    y = np.empty_like(u)
    state = float(u[0])
    for k, value in enumerate(u.tolist()):
        state = a * state + (1.0 - a) * value
        y[k] = state
    return y


def fit_axis(
    axis: str,
    setpoint_t_s: np.ndarray,
    setpoint: np.ndarray,
    measured_t_s: np.ndarray,
    measured: np.ndarray,
) -> AxisFit:
    """The ``(d, tau)`` that best explain ``measured`` from ``setpoint`` (both in rad/s)."""
    start = max(setpoint_t_s[0], measured_t_s[0])
    end = min(setpoint_t_s[-1], measured_t_s[-1])
    if end - start < 2.0:
        raise ValueError(f"{axis}: under 2 s of overlapping setpoints and rates")
    t = np.arange(start, end, GRID_S)
    held = setpoint[np.clip(np.searchsorted(setpoint_t_s, t, side="right") - 1, 0, None)]
    y = np.interp(t, measured_t_s, measured)
    best = (math.inf, 0.0, 0.0)
    shifts = np.rint(DEAD_TIMES_S / GRID_S).astype(int)
    skip = int(shifts.max())  # compare over the same samples for every dead time
    for lag in LAGS_S:
        response = first_order(held, float(lag), GRID_S)
        for shift in shifts:
            predicted = response[skip - shift : response.size - shift]
            rms = float(np.sqrt(np.mean((predicted - y[skip:]) ** 2)))
            if rms < best[0]:
                best = (rms, shift * GRID_S, float(lag))
    return AxisFit(
        axis=axis,
        dead_time_s=round(best[1], 4),
        lag_s=best[2],
        fit_rms_rad_s=best[0],
        setpoint_rms_rad_s=float(np.std(held)),
        samples=int(t.size),
    )


def recommend(fits: list[AxisFit]) -> float | None:
    """``px4.actuation_lag_s`` from roll and pitch; None if neither was excited."""
    axis = _slowest_tilt_axis(fits)
    return None if axis is None else axis.actuation_lag_s


def recommend_rate_lag(fits: list[AxisFit]) -> float | None:
    """``px4.rate_lag_s``: the first-order lag of the axis ``recommend`` took."""
    axis = _slowest_tilt_axis(fits)
    return None if axis is None else axis.lag_s


def _slowest_tilt_axis(fits: list[AxisFit]) -> AxisFit | None:
    tilt = [f for f in fits if f.axis in ("roll", "pitch") and f.excited]
    return max(tilt, key=lambda f: f.actuation_lag_s) if tilt else None


def report(fits: list[AxisFit], source: str) -> tuple[str, dict]:
    """The table to print and the JSON to write."""
    lines = [
        f"Rate loop of {source} (first-order lag after a dead time, least squares):",
        f"{'axis':>6} | {'dead time s':>11} | {'lag s':>6} | {'L = d + lag/2':>13} | "
        f"{'fit rms rad/s':>13} | {'setpoint rms':>12}",
    ]
    for f in fits:
        note = "" if f.excited else "  (too little motion to tell)"
        lines.append(
            f"{f.axis:>6} | {f.dead_time_s:>11.3f} | {f.lag_s:>6.3f} | "
            f"{f.actuation_lag_s:>13.3f} | {f.fit_rms_rad_s:>13.3f} | "
            f"{f.setpoint_rms_rad_s:>12.3f}{note}"
        )
    lag, rate_lag = recommend(fits), recommend_rate_lag(fits)
    lines.append(
        "no recommendation: roll and pitch barely moved (fly a few seconds of stick input)"
        if lag is None
        else f"recommended px4.actuation_lag_s: {lag:.3f}, px4.rate_lag_s: {rate_lag:.3f}"
    )
    return "\n".join(lines), {
        "source": source,
        "axes": [asdict(f) | {"actuation_lag_s": f.actuation_lag_s} for f in fits],
        "actuation_lag_s": lag,
        "rate_lag_s": rate_lag,
    }
