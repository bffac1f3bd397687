"""Is PX4's new odometry sample a state the vehicle can be in? Jumps, resets and glitches.

An estimate that jumps +500 m, or reports 900 m/s, for 1.5 s flew the vehicle into the floor
at full throttle (issue 13, item 7): the controller chased the jump, and nothing noticed.
Each new sample is checked against the last one accepted, carried forward at its velocity:

    |p - (p_last + v_last dt)| <= POSITION_TOLERANCE_M + A_MAX dt^2 / 2
    |v - v_last|               <= VELOCITY_TOLERANCE_M_S + A_MAX dt
    |v|                        <= MAX_SPEED_M_S

with ``dt`` the time since the last accepted sample, so that after rejected samples the
allowance grows as the vehicle could really have moved (a multirotor does not accelerate
beyond ``A_MAX``, 3 g, nor fly at ``MAX_SPEED_M_S`` near anything this filter guards).

- A sample that fails is **implausible**: not flown on. The tracker keeps predicting from the
  last accepted state, and if none is accepted for ``px4.odometry_timeout_s`` that is a fault
  (Hold), whose reason is the check's.
- A sample whose ``reset_counter`` changed is an **estimator reset** (PX4's EKF says it moved
  its estimate: a GPS or height reset): accepted, and the jump (the sample minus where the last
  one would be now) is handed on, so that the reference moves with the estimate instead of
  flying the vehicle back to the old anchor, and the obstacles and the map move with it
  (``obstacle_source.py``). PX4 counts resets in ODOMETRY's ``reset_counter``; where it is not
  known (None) only the plausibility check applies.
- PX4's counter sums its EKF's position, velocity *and* attitude resets, so a reset may turn
  the frame too (a heading reset). How much is the attitude's change over the sample beyond
  what the body rates explain, ``angle(exp([w_last dt]x)^T R_last^T R)``: beyond
  ``MAX_TRANSLATION_ONLY_TURN_RAD`` (1 deg: 1.7 cm at 1 m, 8.7 cm at 5 m) the reset is a
  turn, and what was mapped cannot be moved into the new frame by a translation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.frames import exp_so3

POSITION_TOLERANCE_M = 0.5
VELOCITY_TOLERANCE_M_S = 2.0
A_MAX_M_S2 = 30.0
MAX_SPEED_M_S = 30.0
MAX_TRANSLATION_ONLY_TURN_RAD = math.radians(1.0)


@dataclass(frozen=True)
class Verdict:
    kind: str  # "ok", "reset" or "implausible"
    reason: str = ""
    jump_ned: np.ndarray | None = None  # for a reset: the estimate's jump
    turn_rad: float = 0.0  # for a reset: how far the attitude turned beyond the rates


class EstimateCheck:
    def __init__(self) -> None:
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None
        self._last_attitude: tuple[np.ndarray, np.ndarray] | None = None  # R, rates
        self._reset_counter: int | None = None
        self.implausible = 0
        self.resets = 0

    def check(
        self,
        t_s: float,
        position_ned: np.ndarray,
        velocity_ned: np.ndarray,
        reset_counter,
        R_body_to_ned: np.ndarray | None = None,
        rates_frd_rad_s: np.ndarray | None = None,
    ) -> Verdict:
        """One new sample (its autopilot stamp ``t_s``); the verdict on it. With the
        attitude and body rates a reset also says how far it turned the frame."""
        p = np.asarray(position_ned, dtype=float)
        v = np.asarray(velocity_ned, dtype=float)
        counter_changed = (
            reset_counter is not None
            and self._reset_counter is not None
            and reset_counter != self._reset_counter
        )
        if reset_counter is not None:
            self._reset_counter = reset_counter
        last = self._last
        if not np.isfinite(p).all():
            return self._reject("position not finite")
        speed = float(np.linalg.norm(v))
        if not math.isfinite(speed) or speed > MAX_SPEED_M_S:
            return self._reject(f"speed {speed:.1f} m/s is beyond {MAX_SPEED_M_S:g} m/s")
        if last is None:
            self._last = (t_s, p, v)
            self._keep_attitude(R_body_to_ned, rates_frd_rad_s)
            return Verdict("ok")
        t_last, p_last, v_last = last
        dt = max(t_s - t_last, 0.0)
        expected = p_last + v_last * dt
        if counter_changed:
            turn_rad = self._turn_rad(dt, R_body_to_ned)
            self._last = (t_s, p, v)
            self._keep_attitude(R_body_to_ned, rates_frd_rad_s)
            self.resets += 1
            jump = p - expected
            return Verdict("reset", f"reset_counter {reset_counter}", jump, turn_rad)
        off_m = float(np.linalg.norm(p - expected))
        allowed_m = POSITION_TOLERANCE_M + 0.5 * A_MAX_M_S2 * dt * dt
        if off_m > allowed_m:
            return self._reject(
                f"position jumped {off_m:.2f} m in {dt:.3f} s (at most {allowed_m:.2f} m)"
            )
        dv = float(np.linalg.norm(v - v_last))
        allowed_m_s = VELOCITY_TOLERANCE_M_S + A_MAX_M_S2 * dt
        if dv > allowed_m_s:
            return self._reject(
                f"velocity jumped {dv:.2f} m/s in {dt:.3f} s (at most {allowed_m_s:.2f} m/s)"
            )
        self._last = (t_s, p, v)
        self._keep_attitude(R_body_to_ned, rates_frd_rad_s)
        return Verdict("ok")

    def _keep_attitude(self, R: np.ndarray | None, rates: np.ndarray | None) -> None:
        ok = R is not None and rates is not None and np.isfinite(R).all()
        self._last_attitude = (np.asarray(R), np.asarray(rates)) if ok else None

    def _turn_rad(self, dt: float, R: np.ndarray | None) -> float:
        """The attitude's change since the last sample beyond its body rates' (0: unknown)."""
        if self._last_attitude is None or R is None or not np.isfinite(R).all():
            return 0.0
        R_last, rates = self._last_attitude
        w = np.where(np.isfinite(rates), rates, 0.0) * dt
        residual = (R_last @ exp_so3(w)).T @ np.asarray(R, dtype=float)
        cos_angle = 0.5 * (float(np.trace(residual)) - 1.0)
        return math.acos(min(1.0, max(-1.0, cos_angle)))

    def _reject(self, reason: str) -> Verdict:
        self.implausible += 1
        return Verdict("implausible", f"odometry implausible: {reason}")
