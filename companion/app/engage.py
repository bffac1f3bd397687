"""The engage sequence: how the app asks PX4 to arm, take off and enter Offboard.

PX4 decides, and says so late: arming is denied until its estimator has converged (MAVSDK's
health ``is_armable``), a new mode shows only in its next HEARTBEAT (1 Hz), and takeoff ends
within ``NAV_MC_ALT_RAD`` of the altitude asked. So the sequence is a list of steps, each a
request and the condition in PX4's own reports that confirms it:

    WAIT_READY   --armable and local position ok-->                  (no request)
    ARM          arm                 confirmed by: armed
    TAKE_OFF     takeoff             confirmed by: in air, and PX4 back in Hold (takeoff done)
    OFFBOARD     start Offboard      confirmed by: HEARTBEAT says OFFBOARD

``auto`` engage runs them all; an operator's engage only OFFBOARD (PX4 is already flying).
At most one request is outstanding. One that fails (denied, no answer) or whose effect PX4
does not report within ``confirm_timeout_s`` is retried after a backoff that doubles up to
``max_backoff_s``; when the whole sequence has taken longer than ``timeout_s`` it ends
failed, with the last reason PX4 gave (its STATUSTEXT, or the request's error). Nothing here
does I/O or reads a clock: the app passes ``now`` and PX4's status in, runs the request it
gets back and reports how it ended.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class Step(enum.Enum):
    WAIT_READY = "wait_ready"
    ARM = "arm"
    TAKE_OFF = "take_off"
    OFFBOARD = "offboard"


class Request(enum.Enum):
    ARM = "arm"
    TAKE_OFF = "take_off"
    START_OFFBOARD = "start_offboard"


AUTO_STEPS = (Step.WAIT_READY, Step.ARM, Step.TAKE_OFF, Step.OFFBOARD)
OFFBOARD_ONLY = (Step.OFFBOARD,)
REQUEST_OF = {Step.ARM: Request.ARM, Step.TAKE_OFF: Request.TAKE_OFF,
              Step.OFFBOARD: Request.START_OFFBOARD}  # fmt: skip


@dataclass(frozen=True)
class Px4View:
    """What the sequence reads of PX4 each tick (from telemetry, i.e. PX4's own reports)."""

    armable: bool
    local_position_ok: bool
    armed: bool
    in_air: bool  # landed state IN_AIR
    taking_off: bool  # landed state TAKING_OFF
    flight_mode: str  # MAVSDK's name: HOLD, TAKEOFF, OFFBOARD, ...


@dataclass(frozen=True)
class EngageSettings:
    timeout_s: float = 60.0  # the whole sequence
    confirm_timeout_s: float = 3.0  # a request's effect must show in PX4's reports by then
    first_backoff_s: float = 1.0
    max_backoff_s: float = 8.0


class EngageSequence:
    def __init__(self, steps: tuple[Step, ...], settings: EngageSettings, now_s: float) -> None:
        self.steps = steps
        self.settings = settings
        self.started_s = now_s
        self.index = 0
        self.outstanding: Request | None = None
        self.sent_s: float | None = None  # when the current step's request last went out
        self.retry_at_s = now_s
        self.backoff_s = settings.first_backoff_s
        self.attempts = 0
        self.last_reason = ""
        self.failed: str | None = None
        self.log: list[str] = []  # what happened, for the app to log (drained by it)

    @property
    def step(self) -> Step | None:
        return self.steps[self.index] if self.index < len(self.steps) else None

    @property
    def done(self) -> bool:
        return self.index >= len(self.steps)

    def note_px4_text(self, text: str) -> None:
        """PX4's STATUSTEXT while engaging: the reason a denial gives."""
        self.last_reason = text

    def update(self, now_s: float, px4: Px4View) -> Request | None:
        """Advance on what PX4 reports; the request to send now, if any."""
        if self.failed is not None or self.done:
            return None
        while not self.done and self._confirmed(self.steps[self.index], px4):
            self._advance(now_s, f"{self.steps[self.index].value} confirmed by PX4")
        if self.done:
            return None
        if now_s - self.started_s > self.settings.timeout_s:
            reason = self.last_reason or f"no confirmation of {self.step.value}"
            self.failed = f"{self.step.value} not done in {self.settings.timeout_s:g} s: {reason}"
            self.log.append(f"failed: {self.failed}")
            return None
        step = self.steps[self.index]
        if step == Step.WAIT_READY or self.outstanding is not None:
            return None
        if self.sent_s is not None and self._under_way(step, px4):
            return None  # PX4 is doing it (a takeoff to a high altitude takes a while)
        if self.sent_s is not None and now_s - self.sent_s > self.settings.confirm_timeout_s:
            self._retry_later(now_s, f"{step.value} sent but PX4 did not report it")
        if self.sent_s is None and now_s >= self.retry_at_s:
            if step == Step.TAKE_OFF and not px4.armed:  # disarmed meanwhile: arm again
                self.index = self.steps.index(Step.ARM) if Step.ARM in self.steps else self.index
                step = self.steps[self.index]
            self.outstanding = REQUEST_OF[step]
            self.sent_s = now_s
            self.attempts += 1
            self.log.append(f"request {self.outstanding.value} attempt {self.attempts}")
            return self.outstanding
        return None

    def on_result(self, request: Request, now_s: float, error: str | None) -> None:
        """How the request that was running ended (``error`` None: accepted)."""
        if request != self.outstanding:
            return
        self.outstanding = None
        if error is not None:
            text = f"{request.value} refused: {error}"
            if self.last_reason:
                text += f" (PX4: {self.last_reason})"
            self._retry_later(now_s, text)
        # Accepted: the step is confirmed only by PX4's reports, within confirm_timeout_s.

    def _confirmed(self, step: Step, px4: Px4View) -> bool:
        if step == Step.WAIT_READY:
            return px4.armable and px4.local_position_ok
        if step == Step.ARM:
            return px4.armed
        if step == Step.TAKE_OFF:
            # Takeoff done: PX4 switches to Hold once within NAV_MC_ALT_RAD of the altitude.
            return px4.armed and px4.in_air and px4.flight_mode == "HOLD"
        return px4.flight_mode == "OFFBOARD"

    @staticmethod
    def _under_way(step: Step, px4: Px4View) -> bool:
        under_way = px4.in_air or px4.taking_off or px4.flight_mode == "TAKEOFF"
        return step == Step.TAKE_OFF and px4.armed and under_way

    def _advance(self, now_s: float, why: str) -> None:
        self.log.append(why)
        self.index += 1
        self.outstanding = None
        self.sent_s = None
        self.retry_at_s = now_s
        self.backoff_s = self.settings.first_backoff_s
        self.attempts = 0

    def _retry_later(self, now_s: float, why: str) -> None:
        self.last_reason = why
        self.log.append(f"{why}; retrying in {self.backoff_s:g} s")
        self.sent_s = None
        self.retry_at_s = now_s + self.backoff_s
        self.backoff_s = min(self.backoff_s * 2.0, self.settings.max_backoff_s)
