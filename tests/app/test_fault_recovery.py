"""Every fault sends the vehicle to Hold, and an explicit engage brings it back once the
fault's cause is gone, never before (issue 13, item 8: a fault used to latch for the life of
the process). The app flies the fast mode's in-process PX4 on a simulated clock.
"""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np
import pytest

from companion.app.app import CompanionApp
from companion.app.faults import EXCEPTION_QUIET_TICKS
from companion.app.state_machine import State
from companion.core.obstacles import ObstacleSet
from companion.edges.operator import VelocityCommand
from companion.sim.fast import PHYSICS_RATE_HZ, SimLink, _inline, _settings
from companion.sim.scenario import load_scenario

TICK_S = 0.01


class Flight:
    """The app and the in-process PX4, ticked at 100 Hz of simulated time."""

    def __init__(self, tmp_path) -> None:
        scenario = load_scenario("hallway")
        self.clock = [0.0]
        self.link = SimLink(scenario, self.clock)
        self.app = CompanionApp(_settings(scenario, True, tmp_path), self.link)
        self.app.blocking = _inline
        self.app.state = State.WAITING_ODOMETRY
        self.odometry_frozen = False
        self.fail_next_tick = False

    async def ticks(self, count: int, guarded: bool = True) -> None:
        substeps = round(PHYSICS_RATE_HZ * TICK_S)
        for _ in range(count):
            for _ in range(substeps):
                self.clock[0] += 1.0 / PHYSICS_RATE_HZ
                self.link.step(1.0 / PHYSICS_RATE_HZ)
            if not self.odometry_frozen:
                self.link.publish_odometry()
            if self.fail_next_tick:
                self.fail_next_tick = False
                real_status = self.link.status
                self.link.status = lambda: (_ for _ in ()).throw(RuntimeError("a bug"))
                self.app._guarded_tick(self.clock[0])
                self.link.status = real_status
            elif guarded:
                self.app._guarded_tick(self.clock[0])
            await asyncio.sleep(0)  # an engage request or a Hold (inline) completes
            await asyncio.sleep(0)

    async def until(self, state: State, limit_s: float) -> None:
        for _ in range(round(limit_s / TICK_S)):
            if self.app.state == state:
                return
            await self.ticks(1)
        assert self.app.state == state, f"not {state.value} after {limit_s} s"

    def engage(self) -> None:
        self.app.operator.engage_requested = True


async def _flying(tmp_path) -> Flight:
    flight = Flight(tmp_path)
    await flight.until(State.FLYING, 30.0)  # the simulator's auto engage: arm, take off
    await flight.ticks(100)
    return flight


async def _refused_then_recovered(flight: Flight, cause_gone) -> list[str]:
    """In Hold: an engage now is refused (the cause persists); once ``cause_gone()`` has run,
    an engage flies again and the fault is cleared."""
    await flight.until(State.HOLDING, 3.0)
    assert flight.link.mode == "HOLD"  # the Hold reached PX4
    fault = flight.app.fault
    assert fault is not None
    flight.engage()
    await flight.ticks(20)
    assert flight.app.state == State.HOLDING  # refused ...
    assert flight.app.operator.engage_requested is False  # ... and used up: no engage later
    assert flight.app.fault == fault
    await cause_gone()
    await flight.ticks(10)
    assert flight.app.state == State.HOLDING  # no engage of its own
    flight.engage()
    await flight.until(State.FLYING, 5.0)
    assert flight.app.fault is None
    assert flight.link.mode == "OFFBOARD"
    return [fault]


def test_odometry_that_went_stale_and_came_back(tmp_path, caplog) -> None:
    async def scenario() -> None:
        flight = await _flying(tmp_path)
        flight.odometry_frozen = True

        async def resume() -> None:
            flight.odometry_frozen = False
            await flight.ticks(5)

        (fault,) = await _refused_then_recovered(flight, resume)
        assert fault.startswith("odometry stale")

    with caplog.at_level("WARNING"):
        asyncio.run(scenario())
    assert "event=engage_refused" in caplog.text
    assert "event=fault_cleared" in caplog.text


def test_a_loop_stall_the_watchdog_caught(tmp_path) -> None:
    async def scenario() -> None:
        flight = await _flying(tmp_path)
        flight.app.watchdog.tripped.set()
        await flight.until(State.HOLDING, 1.0)
        # The loop ticks again: the stall is over, so an engage is taken at once.
        flight.engage()
        await flight.until(State.FLYING, 5.0)
        assert flight.app.fault is None
        assert not flight.app.watchdog.tripped.is_set()

    asyncio.run(scenario())


def test_overruns_in_a_row(tmp_path) -> None:
    async def scenario() -> None:
        flight = await _flying(tmp_path)
        app = flight.app
        late = 2.0 * app.period_s
        for _ in range(app.settings.loop.max_consecutive_overruns):
            app._tick_ended(flight.clock[0], 0.0, late, True)
        assert app.fault.startswith("loop overran")
        await flight.until(State.HOLDING, 1.0)
        app._tick_ended(flight.clock[0], 0.0, late, True)  # still overrunning
        flight.engage()
        await flight.ticks(5)
        assert app.state == State.HOLDING

        async def on_time() -> None:
            app._tick_ended(flight.clock[0], 0.0, 0.1 * app.period_s, True)

        await on_time()
        flight.engage()
        await flight.until(State.FLYING, 5.0)
        assert app.fault is None

    asyncio.run(scenario())


def test_an_exception_in_a_tick(tmp_path) -> None:
    async def scenario() -> None:
        flight = await _flying(tmp_path)
        flight.fail_next_tick = True

        async def quiet() -> None:
            await flight.ticks(EXCEPTION_QUIET_TICKS)

        (fault,) = await _refused_then_recovered(flight, quiet)
        assert "RuntimeError('a bug')" in fault

    asyncio.run(scenario())


@pytest.mark.parametrize("switch_back_first", [False, True])
def test_in_pilot_mode_the_pilots_switch_recovers_once_px4_left_offboard(
    tmp_path, switch_back_first
) -> None:
    """After a fault's Hold, PX4 in Offboard is the pilot's switch only if PX4 was seen out
    of Offboard since: a Hold that has not yet taken effect must not re-engage."""
    from companion.app.state_machine import EngageMode

    async def scenario() -> None:
        flight = await _flying(tmp_path)
        app = flight.app
        app.mode = EngageMode.PILOT
        app.watchdog.tripped.set()
        real_hold = flight.link.hold
        flight.link.hold = lambda: None  # the Hold does not take: PX4 stays in Offboard
        await flight.until(State.HOLDING, 1.0)
        await flight.ticks(20)
        assert app.state == State.HOLDING  # PX4 still in Offboard: not the pilot's switch
        if switch_back_first:
            real_hold()  # the pilot flips out of Offboard ...
            await flight.ticks(10)
            flight.link.mode = "OFFBOARD"  # ... and back in
            await flight.until(State.FLYING, 1.0)
            assert app.fault is None
        flight.link.hold = real_hold

    asyncio.run(scenario())


def test_nan_odometry_is_a_fault_that_says_so_and_status_shows_a_stopped_log(tmp_path):
    """Issue 13, item 11: it read "odometry stale (0.000 s old)"."""
    import dataclasses

    import numpy as np

    async def scenario() -> None:
        flight = await _flying(tmp_path)
        flight.app.open_edges()  # the flight log
        flight.odometry_frozen = True
        odo = flight.link.odometry
        flight.link.odometry = dataclasses.replace(
            odo, position_ned=np.array([np.nan, 0.0, -1.0]), time_usec=odo.time_usec + 10_000
        )
        await flight.until(State.HOLDING, 1.0)
        assert flight.app.fault.startswith("odometry not finite")
        assert flight.app.status()["flight_log_problem"] is None
        flight.app.flight_log.problem = "disk full"
        assert flight.app.status()["flight_log_problem"] == "disk full"
        flight.app.flight_log.close()

    asyncio.run(scenario())


class StillPerception:
    """A perception process that publishes nothing: ``clouds`` so far, ``failed`` or not."""

    def __init__(self, clouds: int, failed: bool) -> None:
        self.clouds, self.failed = clouds, failed

    def add_pose(self, *args) -> None:
        pass


def test_before_the_first_cloud_perception_is_waiting_not_stale(tmp_path, caplog) -> None:
    async def scenario() -> None:
        flight = Flight(tmp_path)
        flight.app.perception.process = StillPerception(clouds=0, failed=False)
        flight.clock[0] = 1234.0  # the uptime the stale age used to report
        await flight.ticks(120)

    with caplog.at_level("WARNING"):
        asyncio.run(scenario())
    assert "event=perception_waiting reason='no cloud yet'" in caplog.text
    assert "event=perception_stale" not in caplog.text


def test_a_perception_that_kept_dying_says_so_in_the_service_status(tmp_path) -> None:
    async def scenario() -> None:
        flight = Flight(tmp_path)
        flight.app.perception.process = StillPerception(clouds=40, failed=True)
        await flight.ticks(60)
        assert "perception FAILED (its process kept dying)" in flight.app.service_status()

    asyncio.run(scenario())


class LaggingStatus:
    """PX4 reports its mode late: a heartbeat (about 1 s on PX4 SITL) after it switched."""

    def __init__(self, link, lag_s: float) -> None:
        self.link, self.lag_s = link, lag_s
        self.reported_mode, self.changed_s, self.pending = link.mode, 0.0, link.mode
        self.real_status = link.status
        link.status = self.status

    def status(self):
        s = self.real_status()
        now = self.link.clock[0]
        if self.link.mode != self.pending:
            self.pending, self.changed_s = self.link.mode, now
        if now - self.changed_s >= self.lag_s:
            self.reported_mode = self.pending
        return dataclasses.replace(s, flight_mode=self.reported_mode)


def test_what_px4_flies_before_the_app_sees_offboard_is_level_and_braking(tmp_path) -> None:
    """A re-engage after a kick-out, riding a wall: PX4 flies the setpoints from its switch
    to Offboard, a second before its status says so. Those setpoints must hold the vehicle
    by themselves (core/standby.py): on PX4 SITL they had been the filter's answers computed
    as if nothing flew them, and the vehicle fell from 2 m into the ground. (This simulator's
    ideal vehicle did not diverge on those either: the old setpoints stayed within these
    bounds here. test_standby.py holds the law; sitl_tests/test_chaos.py the PX4 case.)"""

    async def scenario() -> None:
        flight = await _flying(tmp_path)
        link, app = flight.link, flight.app
        start = link.physics.position_ned.copy()
        ys, zs = np.meshgrid(np.arange(-3.0, 3.0, 0.2), np.arange(-3.0, 0.0, 0.2))
        wall = np.column_stack(
            (np.full(ys.size, start[0] + 1.5), start[1] + ys.ravel(), zs.ravel())
        )

        async def at_the_wall(ticks: int, engage: bool = False) -> None:
            for _ in range(ticks):
                app.obstacles.publish(ObstacleSet.from_points(wall, stamp_s=flight.clock[0]))
                app.operator.command = VelocityCommand(
                    np.array([1.5, 0.0, 0.0]), 0.0, flight.clock[0]
                )
                await flight.ticks(1)

        await at_the_wall(300)  # riding the wall's barrier
        lag = LaggingStatus(link, 1.0)
        link.hold()  # the pilot's switch to Hold
        await at_the_wall(150)  # seen a second late
        assert app.state == State.YIELDED
        flight.engage()
        sent, heights = [], []
        for _ in range(150):
            await at_the_wall(1)
            if link.mode == "OFFBOARD" and lag.reported_mode != "OFFBOARD":
                sent.append(link.setpoint)
                heights.append(-link.physics.position_ned[2])
        assert len(sent) >= 80  # PX4 flew them for most of the lag
        hover = app.thrust.hover_throttle
        assert max(np.abs(rates).max() for rates, _ in sent) <= 2.0
        assert all(0.6 * hover <= throttle <= 1.4 * hover for _, throttle in sent)
        assert max(heights) - min(heights) < 0.3
        await at_the_wall(300)
        assert app.state == State.FLYING

    asyncio.run(scenario())
