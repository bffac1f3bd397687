"""Runs the engage sequence (``engage.py``) against the PX4 link: its requests go to a worker
thread one at a time, their outcome and PX4's STATUSTEXT come back to the sequence, and
what happened is logged (``event=engage ...``).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

from ..edges.px4 import Px4Link, Px4Status
from .engage import AUTO_STEPS, OFFBOARD_ONLY, EngageSequence, EngageSettings, Px4View, Request

log = logging.getLogger("companion.engage")


def px4_view(status: Px4Status) -> Px4View:
    return Px4View(
        armable=status.armable,
        local_position_ok=status.local_position_ok,
        armed=status.armed,
        in_air=status.landed_state == "IN_AIR",
        taking_off=status.landed_state == "TAKING_OFF",
        flight_mode=status.flight_mode,
    )


class EngageRunner:
    def __init__(
        self,
        link: Px4Link,
        settings: EngageSettings,
        takeoff_altitude_m: float,
        blocking: Callable[..., Awaitable],
    ) -> None:
        self.link = link
        self.settings = settings
        self.takeoff_altitude_m = takeoff_altitude_m
        self.blocking = blocking  # how a blocking PX4 call runs (a thread; inline when simulated)
        self.sequence: EngageSequence | None = None
        self.ground_z_ned: float | None = None  # where the vehicle stood when it armed
        self._texts_seen = 0
        self._now_s = 0.0  # the latest tick's time: results are stamped on the loop's clock

    def begin(self, now_s: float, status: Px4Status, from_ground: bool, z_ned: float) -> None:
        """``from_ground``: arm and take off first (auto engage); else Offboard only."""
        steps = AUTO_STEPS if from_ground and not status.armed else OFFBOARD_ONLY
        self.sequence = EngageSequence(steps, self.settings, now_s)
        self.ground_z_ned = z_ned if steps is AUTO_STEPS else None
        self._texts_seen = self.link.status_text_count
        log.warning("event=engage begin steps=%s", ",".join(s.value for s in steps))

    @property
    def done(self) -> bool:
        return self.sequence is not None and self.sequence.done

    @property
    def failed(self) -> str | None:
        return None if self.sequence is None else self.sequence.failed

    def update(self, now_s: float, status: Px4Status) -> None:
        seq = self.sequence
        if seq is None:
            return
        self._now_s = now_s
        count = self.link.status_text_count
        texts = list(self.link.status_texts)
        fresh = texts[len(texts) - min(count - self._texts_seen, len(texts)) :]
        self._texts_seen = count
        for _t, severity, text in fresh:
            if severity in ("WARNING", "ERROR", "CRITICAL", "ALERT", "EMERGENCY"):
                seq.note_px4_text(text)
        request = seq.update(now_s, px4_view(status))
        for line in seq.log:
            log.warning("event=engage %s", line)
        seq.log.clear()
        if request is not None:
            asyncio.get_running_loop().create_task(self._run(request))

    async def _run(self, request: Request) -> None:
        if request == Request.ARM:
            fn, args = self.link.arm, ()
        elif request == Request.TAKE_OFF:
            fn, args = self.link.take_off, (self.takeoff_altitude_m,)
        else:
            fn, args = self.link.start_offboard, ()
        error = None
        try:
            await self.blocking(fn, *args)
            log.info("event=px4_request name=%s result=ok", request.value)
        except Exception as exc:
            error = str(exc) or type(exc).__name__
            log.error("event=px4_request name=%s result=failed error=%s", request.value, error)
        if self.sequence is not None:
            self.sequence.on_result(request, self._now_s, error)

    def cancel(self) -> None:
        self.sequence = None
