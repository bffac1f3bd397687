"""The control loop's deadline clock: a fixed period on the monotonic clock, without drift,
optionally phase-locked to the odometry stream.

Deadlines are ``t0 + k * period``; a late tick does not shift the ones after it (no drift),
and ticks missed entirely are skipped and counted. With phase locking, ``t0`` is nudged a
little each tick so that deadlines fall ``offset`` after odometry arrives: the setpoint then
leaves within a millisecond of the state it was computed from, instead of up to one period
later. The nudge is bounded, so the period itself never changes by more than ``max_slew``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class TickTiming:
    index: int
    deadline_s: float
    lateness_s: float  # how late the tick started after its deadline
    skipped: int  # deadlines missed entirely before this one


class DeadlineClock:
    def __init__(
        self,
        period_s: float,
        start_s: float,
        phase_lock_offset_s: float | None = None,
        max_slew_s: float = 0.0001,
        lock_gain: float = 0.05,
    ) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period must be > 0, got {period_s}")
        self.period_s = period_s
        self.t0 = start_s
        self.k = 0
        self.offset_s = phase_lock_offset_s
        self.max_slew_s = max_slew_s
        self.gain = lock_gain
        self.skipped_total = 0

    def next_deadline(self) -> float:
        return self.t0 + (self.k + 1) * self.period_s

    def start_tick(self, now_s: float) -> TickTiming:
        """Advance to the deadline this tick belongs to (call when woken at/after it)."""
        self.k += 1
        deadline = self.t0 + self.k * self.period_s
        skipped = 0
        if now_s - deadline >= self.period_s:
            skipped = int((now_s - deadline) // self.period_s)
            self.k += skipped
            self.skipped_total += skipped
            deadline = self.t0 + self.k * self.period_s
        return TickTiming(self.k, deadline, now_s - deadline, skipped)

    def observe_arrival(self, arrival_s: float) -> None:
        """Phase-lock: pull the deadline grid toward ``arrival + offset`` by a bounded step."""
        if self.offset_s is None:
            return
        target = arrival_s + self.offset_s
        nearest = self.t0 + round((target - self.t0) / self.period_s) * self.period_s
        error = target - nearest  # in (-period/2, period/2]
        if math.isfinite(error):
            self.t0 += max(-self.max_slew_s, min(self.max_slew_s, self.gain * error))
