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
    px4_hold=False,
    streaming_s=0.0,
    engage_requested=False,
    fault=None,
    engage_pending=False,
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
    assert (s.state, s.action, s.consumed_engage) == (State.ENGAGING, Action.START_OFFBOARD, True)
    s = step(s.state, EngageMode.OPERATOR, given(px4_offboard=True))
    assert s.state == State.FLYING


def test_auto_mode_arms_takes_off_then_starts_offboard():
    s = step(State.STREAMING, EngageMode.AUTO, given(streaming_s=1.5))
    assert (s.state, s.action) == (State.ENGAGING, Action.ARM_AND_TAKE_OFF)
    s = step(s.state, EngageMode.AUTO, given(engage_pending=True, px4_armed=True))
    assert s.action == Action.NONE
    done = given(px4_armed=True, px4_in_air=True, px4_hold=True)
    s = step(s.state, EngageMode.AUTO, done)
    assert (s.state, s.action) == (State.ENGAGING, Action.START_OFFBOARD)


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
    assert (s.state, s.action) == (State.ENGAGING, Action.START_OFFBOARD)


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
