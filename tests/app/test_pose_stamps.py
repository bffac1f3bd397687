"""Poses reach perception through a clock that jumps (issue 13, item 2).

One odometry sample stamped an hour ahead, or an autopilot whose clock restarts, used to stop
every later pose at the app's gate and at the history (both dropped any stamp not newer than
the last): perception found no pose for any scan again and the vehicle stayed braked.
"""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np

from companion.app.app import CompanionApp
from companion.app.state_machine import State
from companion.perception.transform import PoseHistory
from companion.sim.fast import SimLink, _inline, _settings
from companion.sim.scenario import load_scenario


class PoseRecorder:
    """Stands where the perception worker (or process) takes the app's poses."""

    clouds = 0  # none arrive: the app brakes, which does not matter here

    def __init__(self) -> None:
        self.stamps: list[float] = []
        self.history = PoseHistory()

    def add_pose(self, stamp_s: float, position_ned: np.ndarray, R: np.ndarray) -> None:
        self.stamps.append(stamp_s)
        self.history.add(stamp_s, position_ned, R)


def _fly_ticks(app, link, clock, ticks: int, jump_us: int = 0, first_only: bool = True):
    """``ticks`` ticks at 100 Hz (on an event loop: the auto engage starts on it), the
    odometry's stamp moved by ``jump_us`` on the first (or every) sample."""

    async def ticking() -> None:
        for k in range(ticks):
            clock[0] += 0.01
            link.step(0.01)
            link.publish_odometry()
            if jump_us and (k == 0 or not first_only):
                odo = link.odometry
                link.odometry = dataclasses.replace(odo, time_usec=odo.time_usec + jump_us)
            app.tick(clock[0])
            await asyncio.sleep(0)

    asyncio.run(ticking())


def _app_on_the_ground(tmp_path):
    scenario = load_scenario("hallway")
    clock = [0.0]
    link = SimLink(scenario, clock)
    app = CompanionApp(_settings(scenario, True, tmp_path), link)
    app.blocking = _inline
    app.state = State.WAITING_ODOMETRY
    recorder = PoseRecorder()
    app.perception.process = recorder
    return app, link, clock, recorder


def test_a_sample_stamped_an_hour_ahead_does_not_stop_the_poses(tmp_path) -> None:
    app, link, clock, recorder = _app_on_the_ground(tmp_path)
    _fly_ticks(app, link, clock, 50)
    assert app.state == State.STREAMING
    before = len(recorder.stamps)
    assert before > 30
    _fly_ticks(app, link, clock, 50, jump_us=3_600_000_000)  # one sample, 1 h ahead
    after = recorder.stamps[before:]
    assert after[0] > 3600.0  # the glitch itself went through ...
    assert len(after) >= 45  # ... and every honest sample after it too
    assert abs(after[-1] - clock[0]) < 1e-5
    # The history started again from the honest clock: a scan stamped now finds its pose.
    assert recorder.history.at(clock[0] - 0.1) is not None


def test_an_autopilot_clock_that_restarts_keeps_the_poses_coming(tmp_path) -> None:
    app, link, clock, recorder = _app_on_the_ground(tmp_path)
    _fly_ticks(app, link, clock, 300)
    before = len(recorder.stamps)
    # PX4 restarted 3 s in: its stamps start again from zero.
    _fly_ticks(app, link, clock, 50, jump_us=-int(clock[0] * 1e6), first_only=False)
    after = recorder.stamps[before:]
    assert len(after) >= 49
    assert after[-1] < 1.0  # the new clock's
    assert recorder.history.at(after[-1] - 0.1) is not None
