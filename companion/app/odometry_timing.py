"""The state each tick flies on: PX4's newest odometry, or model (9)'s prediction from it.

PX4 sends ODOMETRY on its own schedule (about every 11.7 ms when 100 Hz is asked) and, on a
busy machine, with gaps of 100 ms and more. A late sample is normal, not a fault: between
samples the state is predicted with model (9) (``core.model.propagate``) from the last
odometry and the command sent since, ``u = [Omega, tau]`` held over each tick, so the filter
keeps working on the best estimate there is. A gap longer than ``gap_limit_s`` is a fault
(the app brakes and holds, as before); shorter ones are counted, and each is logged once it
ends, with its length.

The velocity is PX4's made consistent with PX4's own position (``core.velocity_estimate``).

The loop ticks when a new sample arrives (``loop.py``), so the prediction spans only the
time from the sample to the tick (nothing, usually) unless PX4 is late.

Each new sample is checked first (``estimate_check.py``): an implausible one (a jump, a
glitch) is not flown on, as if it had not arrived, so that its age counts from the last
sample accepted and a glitch that lasts is a fault; an estimator reset is accepted and its
jump handed on in ``TrackedState.reset_jump_ned``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..core.model import VehicleState, propagate
from ..core.velocity_estimate import ConsistentVelocity
from ..edges.px4 import Odometry
from .estimate_check import EstimateCheck

log = logging.getLogger("companion.odometry")


@dataclass(frozen=True)
class TrackedState:
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    R_body_to_ned: np.ndarray
    sample_age_s: float  # now minus the newest sample's arrival (inf: none yet)
    predicted: bool  # no new sample since the last tick: this is model (9)'s prediction
    new_sample: bool  # this tick brought a sample not seen before (and accepted)
    usable: bool  # finite, and the newest accepted sample is no older than the gap limit
    implausible: str | None = None  # why the newest sample was not accepted, if it was not
    reset_jump_ned: np.ndarray | None = None  # this tick's estimator reset: how far it moved
    reset_turn_rad: float = 0.0  # ... and how far it turned (estimate_check.py)


@dataclass
class GapStats:
    gaps: int = 0
    predicted_ticks: int = 0
    longest_s: float = 0.0


class OdometryTracker:
    def __init__(
        self, gap_limit_s: float, expected_interval_s: float, mass: float, g: float,
        velocity_time_constant_s: float | None = 0.3,
    ) -> None:  # fmt: skip
        self.gap_limit_s = gap_limit_s
        # An interval this much longer than PX4's schedule is a gap (logged, counted).
        self.gap_threshold_s = max(3.0 * expected_interval_s, 0.03)
        self.mass, self.g = mass, g
        self.stats = GapStats()
        self._last_sample: Odometry | None = None
        self._state: VehicleState | None = None
        self._state_s = 0.0
        self._predicted_in_gap = 0
        self._u_sent = np.zeros(4)
        self.velocity = ConsistentVelocity(velocity_time_constant_s)
        self.check = EstimateCheck()
        self._accepted: Odometry | None = None  # the newest sample flown on
        self._implausible: str | None = None  # the rejection in force, if any

    def update(self, now_s: float, odo: Odometry | None, thrust_n: float) -> TrackedState:
        """The state for the tick at ``now_s`` (call once per tick, before commanding)."""
        if odo is None:
            return TrackedState(np.zeros(3), np.zeros(3), np.eye(3), math.inf, False, False, False)
        new = self._last_sample is None or odo.time_usec != self._last_sample.time_usec
        jump, turn = None, 0.0
        if new:
            self._last_sample = odo
            verdict = self.check.check(
                odo.time_usec * 1e-6, odo.position_ned, odo.velocity_ned, odo.reset_counter,
                odo.R_body_to_ned, odo.rates_frd_rad_s,
            )  # fmt: skip
            if verdict.kind == "implausible":
                new = False  # not flown on: predicted from the last accepted sample
                if self._implausible is None:
                    log.error("event=odometry_rejected reason=%r", verdict.reason)
                self._implausible = verdict.reason
            else:
                if self._implausible is not None:
                    log.warning("event=odometry_plausible_again after=%r", self._implausible)
                self._implausible = None
                if verdict.kind == "reset":
                    jump, turn = verdict.jump_ned, verdict.turn_rad
                    log.warning(
                        "event=estimator_reset jump_ned_m=%s turn_deg=%.2f reason=%r",
                        np.round(jump, 3).tolist(),
                        math.degrees(turn),
                        verdict.reason,
                    )
                self._accept(odo, thrust_n)
        if self._accepted is None:  # nothing plausible yet
            return TrackedState(
                np.zeros(3), np.zeros(3), np.eye(3), math.inf, False, False, False,
                self._implausible,
            )  # fmt: skip
        odo = self._accepted
        age = now_s - odo.received_s
        usable = odo.finite() and age <= self.gap_limit_s
        predicted = not new
        if predicted and now_s > self._state_s:
            # Fly model (9) forward from the last state, with what was sent since.
            start = VehicleState(
                self._state.position_ned, self._state.velocity_ned, self._state.R_body_to_ned,
                thrust_n,
            )  # fmt: skip
            self._state = propagate(start, self._u_sent, now_s - self._state_s, self.mass, self.g)
            self._state_s = now_s
        if predicted:
            self._predicted_in_gap += 1
            self.stats.predicted_ticks += 1
        state = self._state
        return TrackedState(
            state.position_ned, state.velocity_ned, state.R_body_to_ned, age, predicted, new,
            usable, self._implausible, jump, turn,
        )  # fmt: skip

    def _accept(self, odo: Odometry, thrust_n: float) -> None:
        self._on_sample(odo)
        self._accepted = odo
        # The velocity flown on agrees with PX4's own position (velocity_estimate.py); a
        # reset never enters it (a new counter restarts its difference).
        velocity = self.velocity.update(
            odo.time_usec * 1e-6, odo.position_ned, odo.velocity_ned, self.check.resets
        )
        self._state = VehicleState(odo.position_ned, velocity, odo.R_body_to_ned, thrust_n)
        self._state_s = odo.received_s

    def commanded(self, u_sent: np.ndarray) -> None:
        """What went out this tick: the prediction flies it until the next sample."""
        self._u_sent = np.array(u_sent, dtype=float)

    def _on_sample(self, odo: Odometry) -> None:
        last = self._accepted
        if last is None:
            return
        interval = odo.received_s - last.received_s
        if interval > self.gap_threshold_s:
            self.stats.gaps += 1
            self.stats.longest_s = max(self.stats.longest_s, interval)
            log.warning(
                "event=odometry_gap gap_s=%.3f predicted_ticks=%d limit_s=%g",
                interval,
                self._predicted_in_gap,
                self.gap_limit_s,
            )
        self._predicted_in_gap = 0


def odometry_problem(odo, tracked: TrackedState) -> str:
    """Why the odometry is not usable, in the fault's words."""
    if odo is not None and not odo.finite():
        return "odometry not finite (NaN or inf in position, velocity or attitude)"
    if tracked.implausible is not None:
        return f"{tracked.implausible} (none plausible for {tracked.sample_age_s:.3f} s)"
    return f"odometry stale ({tracked.sample_age_s:.3f} s old)"
