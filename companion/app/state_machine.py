"""The offboard state machine: every state transition of the app, in one pure function.

    CONNECTING -> WAITING_ODOMETRY -> STREAMING (>= 1 s of setpoints) -> ENGAGING -> FLYING
    ENGAGING --the engage sequence gave up (denied, timed out), or PX4 left Offboard
               before the hand-over--> ENGAGE_FAILED
    FLYING --PX4 left OFFBOARD (pilot, RC, failsafe)--> YIELDED
    any airborne state --fault--> HOLDING
    YIELDED / HOLDING / ENGAGE_FAILED: stream safe setpoints, request nothing, wait for the
    operator.

ENGAGING runs the engage sequence (``engage.py``: arm, take off, Offboard, one request at a
time, each confirmed by PX4's reports); this machine only starts it and reads how it ended.

How ENGAGING happens is configured: ``auto`` (simulation only: arm, take off, then offboard),
``operator`` (an explicit engage request) or ``pilot`` (the pilot switches PX4 to Offboard).
The app never re-engages by itself after a kick-out or a fault: only a new operator request
leaves YIELDED/HOLDING/ENGAGE_FAILED (and in ``pilot`` mode the pilot's switch, made after
PX4 left Offboard, does). After a fault, only once the fault's cause is gone (``faults.py``):
before that the request is refused, and used up.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    CONNECTING = "connecting"
    WAITING_ODOMETRY = "waiting_odometry"
    STREAMING = "streaming"
    ENGAGING = "engaging"
    FLYING = "flying"
    YIELDED = "yielded"
    HOLDING = "holding"
    ENGAGE_FAILED = "engage_failed"


class EngageMode(enum.Enum):
    AUTO = "auto"
    OPERATOR = "operator"
    PILOT = "pilot"


class Action(enum.Enum):
    NONE = "none"
    BEGIN_ENGAGE = "begin_engage"  # start the engage sequence (engage.py)
    COMMAND_HOLD = "command_hold"


@dataclass(frozen=True)
class Inputs:
    connected: bool
    odometry_fresh: bool
    px4_offboard: bool
    px4_armed: bool
    px4_in_air: bool
    streaming_s: float  # how long setpoints have been streamed without a gap
    engage_requested: bool  # consumed by the machine when it acts on it
    fault: str | None  # the watchdogs' reason, if any
    engage_done: bool = False  # the engage sequence has PX4's word that it is in Offboard
    engage_failed: str | None = None  # the engage sequence gave up, and why
    # PX4 has been seen outside Offboard since this process started. Until then an Offboard
    # PX4 is an earlier process's (a restart within COM_OF_LOSS_T), not the pilot's switch.
    offboard_seen_off: bool = True
    # The latched fault's cause persists (faults.py): no engage may clear it yet.
    fault_cause_present: bool = True
    # PX4 has been outside Offboard since the app last stopped flying (entered YIELDED,
    # HOLDING or ENGAGE_FAILED): PX4 in Offboard now is the pilot's switch, not a Hold that
    # has not yet taken effect.
    offboard_left_since_stop: bool = True
    # PX4's setup does not fit the app's (app/estimator_setup.py): no auto or operator engage.
    engage_blocked: str | None = None


@dataclass(frozen=True)
class Step:
    state: State
    action: Action
    reason: str
    consumed_engage: bool = False


MIN_STREAMING_S = 1.0


def step(state: State, mode: EngageMode, inp: Inputs) -> Step:
    """The next state and the one action to take, given this tick's inputs."""
    if not inp.connected:
        if state in (State.FLYING, State.ENGAGING):
            return Step(State.HOLDING, Action.COMMAND_HOLD, "link to PX4 lost")
        if state in (State.YIELDED, State.HOLDING):
            return Step(state, Action.NONE, "link to PX4 lost")
        return Step(State.CONNECTING, Action.NONE, "waiting for PX4")

    if inp.fault is not None and state in (State.FLYING, State.ENGAGING):
        return Step(State.HOLDING, Action.COMMAND_HOLD, inp.fault)
    # A latched fault whose cause persists: nothing may engage (faults.py).
    persisting = inp.fault if inp.fault is not None and inp.fault_cause_present else None

    if state == State.CONNECTING:
        return Step(State.WAITING_ODOMETRY, Action.NONE, "PX4 connected")

    if not inp.odometry_fresh and state in (State.STREAMING, State.WAITING_ODOMETRY):
        return Step(State.WAITING_ODOMETRY, Action.NONE, "no healthy odometry")

    if state == State.WAITING_ODOMETRY:
        return Step(State.STREAMING, Action.NONE, "odometry healthy; streaming setpoints")

    if state == State.STREAMING:
        if inp.streaming_s < MIN_STREAMING_S:
            return Step(state, Action.NONE, "streaming")
        if persisting is not None:
            return Step(state, Action.NONE, f"no engage: {persisting}", inp.engage_requested)
        if mode == EngageMode.PILOT:
            if inp.px4_offboard and not inp.offboard_seen_off:
                return Step(
                    state, Action.NONE, "PX4 already in Offboard at start: waiting for the "
                    "pilot to switch out of it and back",
                )  # fmt: skip
            if inp.px4_offboard:
                return Step(State.FLYING, Action.NONE, "pilot switched to Offboard")
            return Step(state, Action.NONE, "waiting for the pilot's Offboard switch")
        if inp.engage_blocked is not None and mode != EngageMode.PILOT:
            return Step(state, Action.NONE, f"no engage: {inp.engage_blocked}",
                        inp.engage_requested)  # fmt: skip
        if mode == EngageMode.AUTO:
            if inp.px4_armed or inp.px4_in_air:
                # Auto engage only starts a flight from the ground; finding the vehicle already
                # flying means the app restarted mid-flight, and it must not take over by itself.
                return Step(State.YIELDED, Action.NONE, "vehicle already armed/in air: waiting")
            return Step(State.ENGAGING, Action.BEGIN_ENGAGE, "auto engage: arm and take off")
        if inp.engage_requested:
            return Step(State.ENGAGING, Action.BEGIN_ENGAGE, "operator engage", True)
        return Step(state, Action.NONE, "waiting for the operator's engage request")

    if state == State.ENGAGING:
        if inp.engage_done and inp.px4_offboard:
            return Step(State.FLYING, Action.NONE, "PX4 in Offboard")
        if inp.engage_done:
            # The sequence saw Offboard and PX4 now reports otherwise: a mode report a
            # heartbeat old (a Hold the app had just commanded, 1 Hz) or the pilot's switch.
            # Either way not a hand-over; waiting here would wait for ever (chaos, CI).
            return Step(
                State.ENGAGE_FAILED, Action.NONE,
                "PX4 left Offboard before the hand-over (a Hold still under way, or the "
                "pilot's switch): engage again",
            )  # fmt: skip
        if inp.engage_failed is not None:
            return Step(State.ENGAGE_FAILED, Action.NONE, inp.engage_failed)
        return Step(state, Action.NONE, "engaging")

    if state == State.FLYING:
        if not inp.px4_offboard:
            return Step(State.YIELDED, Action.NONE, "PX4 left Offboard; control is the pilot's")
        return Step(state, Action.NONE, "flying")

    # YIELDED, HOLDING or ENGAGE_FAILED: only an explicit request (or the pilot's switch)
    # engages again, and after a fault only once its cause is gone.
    if mode == EngageMode.PILOT and inp.px4_offboard and inp.offboard_left_since_stop:
        if persisting is not None:
            return Step(state, Action.NONE, f"pilot's Offboard switch refused: {persisting}")
        return Step(State.FLYING, Action.NONE, "pilot switched to Offboard again")
    if inp.engage_requested:
        if persisting is not None:
            return Step(state, Action.NONE, f"engage refused: {persisting}", True)
        if not inp.odometry_fresh:
            return Step(state, Action.NONE, "engage refused: no healthy odometry", True)
        if inp.engage_blocked is not None:
            return Step(state, Action.NONE, f"engage refused: {inp.engage_blocked}", True)
        cleared = "" if inp.fault is None else f" (fault {inp.fault!r}: its cause is gone)"
        return Step(State.ENGAGING, Action.BEGIN_ENGAGE, "operator re-engage" + cleared, True)
    return Step(state, Action.NONE, "waiting for the operator")
