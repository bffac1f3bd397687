"""The offboard state machine, transition by transition."""

from __future__ import annotations

import dataclasses

import pytest

from companion.app.state_machine import MIN_STREAMING_S, Action, EngageMode, Inputs, State, step

BASE = Inputs(
    connected=True,
    odometry_fresh=True,
    px4_offboard=False,
    px4_armed=False,
    px4_in_air=False,
    streaming_s=0.0,
    engage_requested=False,
    fault=None,
)


def given(**changes) -> Inputs:
    return dataclasses.replace(BASE, **changes)


def test_startup_sequence_in_operator_mode():
    s = step(State.CONNECTING, EngageMode.OPERATOR, given())
    assert s.state == State.WAITING_ODOMETRY
    s = step(s.state, EngageMode.OPERATOR, given())
    assert s.state == State.STREAMING
    # Not before a full second of setpoints, even if asked.
    s = step(s.state, EngageMode.OPERATOR, given(streaming_s=0.5, engage_requested=True))
    assert (s.state, s.action) == (State.STREAMING, Action.NONE)
    s = step(s.state, EngageMode.OPERATOR, given(streaming_s=MIN_STREAMING_S))
    assert (s.state, s.action) == (State.STREAMING, Action.NONE)
    s = step(s.state, EngageMode.OPERATOR, given(streaming_s=1.2, engage_requested=True))
    assert (s.state, s.action, s.consumed_engage) == (State.ENGAGING, Action.BEGIN_ENGAGE, True)
    # PX4 in Offboard is not enough: the engage sequence must have confirmed it.
    s = step(s.state, EngageMode.OPERATOR, given(px4_offboard=True))
    assert s.state == State.ENGAGING
    s = step(s.state, EngageMode.OPERATOR, given(px4_offboard=True, engage_done=True))
    assert s.state == State.FLYING


def test_auto_mode_begins_the_engage_sequence_and_flies_when_it_is_done():
    s = step(State.STREAMING, EngageMode.AUTO, given(streaming_s=1.5))
    assert (s.state, s.action) == (State.ENGAGING, Action.BEGIN_ENGAGE)
    for _ in range(5):  # the sequence runs: nothing is asked of the machine meanwhile
        s = step(s.state, EngageMode.AUTO, given(px4_armed=True))
        assert (s.state, s.action) == (State.ENGAGING, Action.NONE)
    s = step(s.state, EngageMode.AUTO, given(px4_armed=True, px4_offboard=True, engage_done=True))
    assert s.state == State.FLYING


def test_a_failed_engage_waits_in_engage_failed_until_an_explicit_engage():
    s = step(State.ENGAGING, EngageMode.AUTO, given(engage_failed="arm refused: denied"))
    assert (s.state, s.action) == (State.ENGAGE_FAILED, Action.NONE)
    assert s.reason == "arm refused: denied"
    for _ in range(5):
        s = step(s.state, EngageMode.AUTO, given(streaming_s=10.0))
        assert (s.state, s.action) == (State.ENGAGE_FAILED, Action.NONE)
    s = step(s.state, EngageMode.AUTO, given(engage_requested=True))
    assert (s.state, s.action, s.consumed_engage) == (State.ENGAGING, Action.BEGIN_ENGAGE, True)


def test_pilot_mode_never_requests_offboard():
    s = step(State.STREAMING, EngageMode.PILOT, given(streaming_s=5.0, engage_requested=True))
    assert (s.state, s.action) == (State.STREAMING, Action.NONE)
    s = step(State.STREAMING, EngageMode.PILOT, given(streaming_s=5.0, px4_offboard=True))
    assert s.state == State.FLYING


@pytest.mark.parametrize("mode", list(EngageMode))
def test_leaving_offboard_yields_and_nothing_re_engages_by_itself(mode):
    s = step(State.FLYING, mode, given(px4_offboard=False))
    assert (s.state, s.action) == (State.YIELDED, Action.NONE)
    for _ in range(10):
        s = step(s.state, mode, given(streaming_s=10.0, px4_armed=True, px4_in_air=True))
        assert (s.state, s.action) == (State.YIELDED, Action.NONE)


def test_only_an_explicit_request_re_engages():
    s = step(State.YIELDED, EngageMode.OPERATOR, given(engage_requested=True))
    assert (s.state, s.action) == (State.ENGAGING, Action.BEGIN_ENGAGE)


@pytest.mark.parametrize("state", [State.FLYING, State.ENGAGING])
def test_faults_command_hold(state):
    s = step(state, EngageMode.OPERATOR, given(fault="odometry stale", px4_offboard=True))
    assert (s.state, s.action, s.reason) == (State.HOLDING, Action.COMMAND_HOLD, "odometry stale")


def test_link_loss_in_flight_holds_and_waits():
    s = step(State.FLYING, EngageMode.AUTO, given(connected=False))
    assert (s.state, s.action) == (State.HOLDING, Action.COMMAND_HOLD)
    s = step(s.state, EngageMode.AUTO, given(connected=True))
    assert (s.state, s.action) == (State.HOLDING, Action.NONE)


def test_no_offboard_without_odometry():
    for mode in EngageMode:
        s = step(State.WAITING_ODOMETRY, mode, given(odometry_fresh=False, engage_requested=True))
        assert (s.state, s.action) == (State.WAITING_ODOMETRY, Action.NONE)
        s = step(State.STREAMING, mode, given(odometry_fresh=False, streaming_s=5.0))
        assert s.state == State.WAITING_ODOMETRY


def test_a_fault_blocks_re_engaging_until_cleared():
    s = step(State.HOLDING, EngageMode.OPERATOR, given(engage_requested=True, fault="x"))
    assert s.state == State.HOLDING


@pytest.mark.parametrize(("armed", "in_air"), [(True, False), (False, True), (True, True)])
def test_auto_mode_does_not_take_over_a_vehicle_already_flying(armed, in_air):
    """After a restart mid-flight the app finds PX4 armed/in air: it must not engage itself."""
    s = step(
        State.STREAMING, EngageMode.AUTO, given(streaming_s=2.0, px4_armed=armed, px4_in_air=in_air)
    )
    assert (s.state, s.action) == (State.YIELDED, Action.NONE)
    s = step(s.state, EngageMode.AUTO, given(streaming_s=3.0, px4_armed=armed, px4_in_air=in_air))
    assert (s.state, s.action) == (State.YIELDED, Action.NONE)


def test_a_restart_that_finds_px4_still_in_offboard_does_not_take_over_in_pilot_mode():
    """Restarted within PX4's offboard-loss timeout, the app sees Offboard that an earlier
    process engaged: not the pilot's switch. It waits for a switch out and back."""
    restarted = given(streaming_s=5.0, px4_offboard=True, px4_armed=True, px4_in_air=True)
    s = step(
        State.STREAMING, EngageMode.PILOT, dataclasses.replace(restarted, offboard_seen_off=False)
    )
    assert (s.state, s.action) == (State.STREAMING, Action.NONE)
    assert "already in Offboard" in s.reason
    # the pilot switches out (seen), then back in: now it flies
    s = step(State.STREAMING, EngageMode.PILOT, restarted)
    assert s.state == State.FLYING


@pytest.mark.parametrize("state", [State.HOLDING, State.YIELDED, State.ENGAGE_FAILED])
def test_an_engage_is_refused_while_the_faults_cause_persists_and_taken_once_it_is_gone(state):
    held = given(engage_requested=True, fault="odometry stale", fault_cause_present=True)
    s = step(state, EngageMode.OPERATOR, held)
    assert (s.state, s.action, s.consumed_engage) == (state, Action.NONE, True)
    assert s.reason == "engage refused: odometry stale"
    gone = given(engage_requested=True, fault="odometry stale", fault_cause_present=False)
    s = step(state, EngageMode.OPERATOR, gone)
    assert (s.state, s.action, s.consumed_engage) == (State.ENGAGING, Action.BEGIN_ENGAGE, True)
    assert "its cause is gone" in s.reason


def test_no_engage_from_streaming_while_a_faults_cause_persists():
    for mode in EngageMode:
        inputs = given(
            streaming_s=5.0, engage_requested=True, px4_offboard=mode == EngageMode.PILOT,
            fault="loop overran 5 ticks in a row", fault_cause_present=True,
        )  # fmt: skip
        s = step(State.STREAMING, mode, inputs)
        assert (s.state, s.action) == (State.STREAMING, Action.NONE), mode


def test_the_pilots_switch_counts_only_after_px4_left_offboard():
    not_yet = given(px4_offboard=True, offboard_left_since_stop=False)
    assert step(State.HOLDING, EngageMode.PILOT, not_yet).state == State.HOLDING
    switched = given(px4_offboard=True, offboard_left_since_stop=True)
    assert step(State.HOLDING, EngageMode.PILOT, switched).state == State.FLYING
    persisting = given(px4_offboard=True, fault="x", fault_cause_present=True)
    s = step(State.YIELDED, EngageMode.PILOT, persisting)
    assert (s.state, s.reason) == (State.YIELDED, "pilot's Offboard switch refused: x")


def test_an_engage_without_healthy_odometry_is_refused_and_used_up():
    s = step(State.HOLDING, EngageMode.OPERATOR, given(engage_requested=True, odometry_fresh=False))
    assert (s.state, s.consumed_engage) == (State.HOLDING, True)


def test_an_engage_whose_offboard_is_gone_by_the_next_tick_fails_instead_of_hanging():
    """Re-engaged within a second of a Hold the app commanded, the sequence saw the last
    heartbeat's OFFBOARD and was done at once; the next heartbeat said HOLD. ENGAGING then
    waited for ever (chaos on the mock, in CI): now it is a failed engage, and an explicit
    engage starts over."""
    s = step(State.ENGAGING, EngageMode.OPERATOR, given(engage_done=True, px4_offboard=False))
    assert (s.state, s.action) == (State.ENGAGE_FAILED, Action.NONE)
    assert "left Offboard before the hand-over" in s.reason
    s = step(s.state, EngageMode.OPERATOR, given(engage_requested=True))
    assert (s.state, s.action) == (State.ENGAGING, Action.BEGIN_ENGAGE)
