"""One odometry sample per tick (issue 30, item 6): the tick reads ``link.odometry`` once and
passes that snapshot down, so a sample MAVSDK's thread puts in its place mid-tick changes
nothing of what the tick computes and sends."""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np

from companion.app.app import CompanionApp
from companion.app.state_machine import State
from companion.sim.fast import SimLink, _inline, _settings
from companion.sim.scenario import load_scenario


class ReplacedMidTick(SimLink):
    """After the tick's first read of ``odometry``, MAVSDK's thread 'delivers' another
    sample: 0.5 m off, moving at 1 m/s, turned, newer (every later read gets it)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.replace_after_first_read = False
        self.reads = 0
        self._sample = None

    @property
    def odometry(self):
        self.reads += 1
        sample = self._sample
        if self.replace_after_first_read and self.reads > 1 and sample is not None:
            return dataclasses.replace(
                sample, position_ned=sample.position_ned + 0.5,
                velocity_ned=sample.velocity_ned + 1.0, time_usec=sample.time_usec + 5000,
                rates_frd_rad_s=sample.rates_frd_rad_s + 0.3,
            )  # fmt: skip
        return sample

    @odometry.setter
    def odometry(self, value) -> None:
        self._sample = value


def _flown(tmp_path, replace: bool) -> list[tuple]:
    scenario = load_scenario("hallway")
    clock = [0.0]
    link = ReplacedMidTick(scenario, clock)
    app = CompanionApp(_settings(scenario, True, tmp_path / str(replace)), link)
    app.blocking = _inline
    app.state = State.WAITING_ODOMETRY
    sent = []

    async def ticking() -> None:
        for k in range(400):  # 4 s: streaming, the engage, the climb
            clock[0] += 0.01
            link.step(0.01)
            link.publish_odometry()
            link.replace_after_first_read = replace and k >= 200
            link.reads = 0
            app.tick(clock[0])
            link.replace_after_first_read = False
            if k >= 200:
                rates, throttle = link.setpoint
                sent.append((*np.round(rates, 12), round(throttle, 12)))
            await asyncio.sleep(0)

    asyncio.run(ticking())
    return sent


def test_a_sample_replaced_mid_tick_changes_nothing(tmp_path) -> None:
    honest = _flown(tmp_path, replace=False)
    raced = _flown(tmp_path, replace=True)
    assert len(honest) == 200
    assert raced == honest
