"""The loop's own watchdog, a thread: it must work when the event loop itself is stuck.

MAVSDK resends the last setpoint at 20 Hz by itself, forever, so a hung loop would keep PX4
flying on a stale command. While the vehicle is airborne under the app (Engaging, Flying),
no tick finished for ``loop.stall_timeout_s`` commands Hold from this thread, once; the tick
that runs again raises the stall fault (faults.py) from ``tripped``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger("companion.app")


class LoopWatchdog:
    def __init__(
        self,
        limit_s: float,
        last_tick_end: Callable[[], float],
        airborne: Callable[[], bool],
        hold: Callable[[], None],
    ) -> None:
        self.limit_s = limit_s
        self.last_tick_end = last_tick_end
        self.airborne = airborne
        self.hold = hold
        self.tripped = threading.Event()
        self._stop = False

    def start(self) -> None:
        self._stop = False
        threading.Thread(target=self._watch, name="loop-watchdog", daemon=True).start()

    def stop(self) -> None:
        self._stop = True

    def _watch(self) -> None:
        while not self._stop:
            time.sleep(self.limit_s / 4)
            stalled = time.monotonic() - self.last_tick_end()
            if stalled > self.limit_s and self.airborne() and not self.tripped.is_set():
                self.tripped.set()
                log.error("event=hold reason=loop_stalled stalled_s=%.3f", stalled)
                try:
                    self.hold()
                except Exception as exc:
                    log.error("event=hold_failed error=%s", exc)
