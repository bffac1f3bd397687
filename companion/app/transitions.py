"""What a change of who flies does, and what the state machine's actions start.

``state_machine.step`` decides (pure); this is where its decisions meet the app: the
reference starts again from where the vehicle is, faults clear on an explicit engage, PX4 is
asked to hold or to engage, and the log and the ground station are told. An estimator reset
is followed here too: it moves the hold and the map with the estimate.
"""

from __future__ import annotations

import asyncio
import logging
import math

import numpy as np

from ..core.frames import yaw_of
from . import state_machine as sm
from .estimate_check import MAX_TRANSLATION_ONLY_TURN_RAD
from .odometry_timing import TrackedState

log = logging.getLogger("companion.app")


def follow_estimator_reset(app, now: float, jump_ned: np.ndarray, turn_rad: float) -> None:
    """PX4's EKF moved its estimate (estimate_check.py): the hold and the LiDAR map move
    with it, the configuration's static points stay (obstacle_source.py). A reset that
    also turned the frame cannot be followed by a translation: the map is dropped
    (perception is stale, so the vehicle brakes, until a new scan is mapped)."""
    app.reference.shift(jump_ned)
    translated = turn_rad <= MAX_TRANSLATION_ONLY_TURN_RAD
    obstacles = app.obstacles.follow_reset(jump_ned if translated else None)
    map_fate = app.perception.follow_reset(jump_ned if translated else None)
    if map_fate == "dropped":
        log.warning(
            "event=map_dropped reason='the estimator reset turned the frame %.1f deg'",
            math.degrees(turn_rad),
        )
    if app.flight_log is not None:
        app.flight_log.event(
            now, "estimator_reset", jump_ned_m=jump_ned.tolist(),
            turn_deg=math.degrees(turn_rad), obstacles=obstacles, map=map_fate,
        )  # fmt: skip


def change_state(app, now: float, result: sm.Step, tracked: TrackedState) -> None:
    old, new = app.state, result.state
    log.warning("event=state old=%s new=%s reason=%r", old.value, new.value, result.reason)
    if new == sm.State.ENGAGE_FAILED:
        log.error("event=engage_failed reason=%r", result.reason)
        app.engage_failure = result.reason
    if tracked.usable:
        # Every change of who flies starts from holding where the vehicle is; an auto
        # engage climbs on from where PX4's takeoff ended to the altitude asked.
        goal = None
        ground = app.engage.ground_z_ned
        if new == sm.State.FLYING and old == sm.State.ENGAGING and ground is not None:
            goal = ground - app.settings.px4.takeoff_altitude_m
        app.reference.reset(tracked.position_ned, yaw_of(tracked.R_body_to_ned), goal)
    if new in (sm.State.ENGAGING, sm.State.FLYING) and old != sm.State.ENGAGING:
        app.faults.clear(by=result.reason)  # an explicit engage, the cause gone
        app.engage_failure = None
        app.watchdog.tripped.clear()
    if new in (sm.State.YIELDED, sm.State.HOLDING, sm.State.ENGAGE_FAILED):
        app._offboard_left_since_stop = False
    if new != sm.State.ENGAGING:
        app.engage.cancel()
    if new == sm.State.FLYING:
        log.info(
            "event=hover_throttle source=handover value=%.3f learnt_from_px4_s=%.1f",
            app.thrust.hover_throttle, app.thrust.px4_observed_s,
        )  # fmt: skip
    if app.flight_log is not None:
        app.flight_log.event(now, "state", old=old.value, new=new.value, reason=result.reason)
    app.notices.state_changed(now, new.value, result.reason, app.link.status().flight_mode)
    app.state = new


def act(app, now: float, action: sm.Action, status, tracked: TrackedState) -> None:
    if action == sm.Action.COMMAND_HOLD:
        log.warning("event=hold reason=%r", app.fault)
        app.notices.hold(now, app.fault)
        asyncio.get_running_loop().create_task(hold(app))
    elif action == sm.Action.BEGIN_ENGAGE:
        from_ground = app.mode == sm.EngageMode.AUTO
        app.engage.begin(now, status, from_ground, float(tracked.position_ned[2]))
        app.engage.update(now, status)


async def hold(app) -> None:
    try:
        await app.blocking(app.link.hold)
        log.info("event=px4_request name=hold result=ok")
    except Exception as exc:
        log.error("event=px4_request name=hold result=failed error=%s", exc)
