"""The app keeps trying when the PX4 link cannot be opened, and stops cleanly on request."""

from __future__ import annotations

import asyncio
import logging
import math

import pytest

from companion.app.app import CompanionApp
from companion.app.connect import connect_px4
from companion.config import parse_settings
from companion.edges.px4 import Px4Status


class FlakyLink:
    """Fails to open once (as when the port is taken), then connects."""

    def __init__(self) -> None:
        self.attempts = 0
        self.closed = 0
        self.odometry = None

    def connect(self, timeout_s: float) -> bool:
        self.attempts += 1
        if self.attempts == 1:
            raise ConnectionError("MAVSDK could not open udpin://127.0.0.1:1: 3")
        return True

    def request_rates(self, hz: float) -> None:
        pass

    def status(self) -> Px4Status:
        return Px4Status(True, "HOLD", False, "ON_GROUND", True)

    def hold(self) -> None:
        pass

    def set_wake(self, wake) -> None:
        pass

    def read_param_float(self, name: str) -> float | None:
        return None

    def read_param_int(self, name: str) -> int | None:  # PX4's EKF2 defaults (GPS)
        return {"EKF2_EV_CTRL": 0, "EKF2_GPS_CTRL": 7, "EKF2_MAG_TYPE": 0, "EKF2_HGT_REF": 1}[name]

    def close(self) -> None:
        self.closed += 1


def test_connection_errors_are_retried_not_fatal():
    link = FlakyLink()
    app = CompanionApp(parse_settings({}), link=link)

    async def scenario() -> int:
        task = asyncio.create_task(app.run())
        for _ in range(100):
            await asyncio.sleep(0.05)
            if link.attempts >= 2 and app.stats.ticks > 5:
                break
        app.stop_event.set()
        return await asyncio.wait_for(task, 10)

    assert asyncio.run(scenario()) == 0
    assert link.attempts == 2
    assert app.state.value == "waiting_odometry"  # connected, and no odometry: no offboard
    assert link.closed >= 2  # after the failed attempt, and at shutdown


class RateLimitLink(FlakyLink):
    """Connects at once and answers PX4's rate limits (deg/s), or None for any absent."""

    def __init__(self, rates: dict[str, float]) -> None:
        super().__init__()
        self.attempts = 1
        self.rates = rates

    def read_param_float(self, name: str) -> float | None:
        return self.rates.get(name)


def _connected(settings: dict, rates: dict[str, float]) -> CompanionApp:
    app = CompanionApp(parse_settings(settings), link=RateLimitLink(rates))
    assert asyncio.run(connect_px4(app))
    return app


PX4_RATES = {"MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 180.0, "MC_YAWRATE_MAX": 200.0}


def test_the_qps_rate_bounds_come_from_px4s_own_limits(caplog) -> None:
    caplog.set_level(logging.INFO, logger="companion.app")
    app = _connected({}, PX4_RATES)
    assert app.filter.params.rate_limit_rad_s == pytest.approx(
        (math.radians(220.0), math.radians(180.0), math.radians(200.0))
    )
    assert "event=rate_limits source=px4" in caplog.text


def test_the_configs_rate_bounds_win_and_missing_limits_leave_none(caplog) -> None:
    own = _connected({"filter": {"rate_limit_rad_s": [2.0, 2.0, 1.0]}}, PX4_RATES)
    assert own.filter.params.rate_limit_rad_s == (2.0, 2.0, 1.0)
    partial = _connected({}, {"MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0})
    assert partial.filter.params.rate_limit_rad_s is None
    assert "event=rate_limits source=none" in caplog.text
    off = _connected({"px4": {"rate_limits_from_px4": False}}, PX4_RATES)
    assert off.filter.params.rate_limit_rad_s is None
