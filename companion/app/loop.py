"""The control loop's timing: when a tick runs, and what each tick's timing was.

``loop.timing: odometry`` (the default) ticks when PX4's next ODOMETRY sample arrives, so a
setpoint leaves right after the state it was computed from, on PX4's own schedule (about
every 11.7 ms when 100 Hz is asked, not 10 ms). A sample later than ``1.5 / rate_hz`` after
the previous tick does not hold the loop up: the tick runs on model (9)'s prediction
(``odometry_timing.py``), and again every ``1 / rate_hz`` until samples return. Samples
arriving faster than ``2 * rate_hz`` are skipped (the tick after takes the newest).

``loop.timing: fixed`` ticks on a drift-free ``1 / rate_hz`` grid (``clock.DeadlineClock``),
optionally phase-locked to the odometry stream.

Per tick: the wake-up latency (the tick's start minus the sample's arrival, or the deadline's
lateness with a fixed clock) and the compute time are recorded; a tick whose latency and
compute together exceed the period is an overrun, and ``max_consecutive_overruns`` of them
in a row are a fault.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .clock import DeadlineClock
from .realtime import set_realtime

log = logging.getLogger("companion.loop")
SPIN_S = 0.0004
COARSE_MARGIN_S = 0.003  # asyncio may wake up to ~1 ms late (epoll rounds to ms), plus overhead


STATS_TICKS = 60_000


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0
    consecutive_overruns: int = 0
    skipped: int = 0
    # The last STATS_TICKS ticks' timings (10 min at 100 Hz): memory that cannot grow.
    compute_s: deque[float] = field(default_factory=lambda: deque(maxlen=STATS_TICKS))
    lateness_s: deque[float] = field(default_factory=lambda: deque(maxlen=STATS_TICKS))
    filter_active_ticks: int = 0
    late_ticks: list[tuple[float, int]] = field(default_factory=list)
    # tick start -> the setpoint out
    to_send_s: deque[float] = field(default_factory=lambda: deque(maxlen=STATS_TICKS))
    _window_start: tuple[float, float] | None = field(default=None, repr=False)

    def record(self, now: float, lateness_s: float, compute_s: float, period_s: float) -> bool:
        """One finished tick; True when it overran."""
        self.ticks += 1
        self.compute_s.append(compute_s)
        self.lateness_s.append(lateness_s)
        if lateness_s > 0.0003 and len(self.late_ticks) < 500:
            self.late_ticks.append((round(now, 4), round(lateness_s * 1e6)))
        if lateness_s + compute_s > period_s:
            self.overruns += 1
            self.consecutive_overruns += 1
            return True
        self.consecutive_overruns = 0
        return False

    def window(self, reset: bool, process_time: Callable[[], float] = time.process_time) -> dict:
        """Compute time, lateness and CPU share since the last reset (``bench loop`` asks
        through the operator channel); ``reset`` starts a new window."""
        now, cpu = time.monotonic(), process_time()
        if reset or self._window_start is None:
            self._window_start = (now, cpu)
            self.compute_s.clear()
            self.lateness_s.clear()
            self.to_send_s.clear()
            self.overruns = 0
            self.skipped = 0
            self.late_ticks.clear()
            return {"reset": True}
        t0, c0 = self._window_start
        compute = np.array(self.compute_s) * 1e6
        late = np.array(self.lateness_s) * 1e6
        to_send = np.array(self.to_send_s) * 1e6

        def pct(a: np.ndarray, q: float) -> float | None:
            return float(np.percentile(a, q)) if a.size else None

        return {
            "ticks": int(compute.size),
            "wall_s": now - t0,
            "cpu_share": (cpu - c0) / max(now - t0, 1e-9),
            "compute_us": {"p50": pct(compute, 50), "p99": pct(compute, 99)},
            "to_send_us": {"p50": pct(to_send, 50), "p99": pct(to_send, 99)},
            "lateness_us": {"p50": pct(late, 50), "p99": pct(late, 99), "max": pct(late, 100)},
            "overruns": self.overruns,
            "skipped": self.skipped,
            "late_ticks": self.late_ticks[-50:],
        }

    def log_summary(self) -> None:
        """One ``event=loop_summary`` line at shutdown."""
        if not self.compute_s:
            return
        compute = np.array(self.compute_s) * 1e6
        late = np.array(self.lateness_s) * 1e6
        log.info(
            "event=loop_summary ticks=%d overruns=%d skipped=%d compute_us_p50=%.0f "
            "compute_us_p99=%.0f lateness_us_p50=%.0f lateness_us_p99=%.0f",
            self.ticks, self.overruns, self.skipped, np.median(compute),
            np.percentile(compute, 99), np.median(late), np.percentile(late, 99),
        )  # fmt: skip


class OdometryWake:
    """Set from MAVSDK's thread when a sample arrives; awaited by the loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.event = asyncio.Event()
        self._loop = loop

    def __call__(self) -> None:
        self._loop.call_soon_threadsafe(self.event.set)


async def run_ticks(
    tick: Callable[[float], None],
    arrival_s: Callable[[], float | None],
    on_tick_end: Callable[[float, float, float, bool], None],
    stop_event: asyncio.Event,
    wake: OdometryWake | None,
    period_s: float,
    phase_lock_offset_s: float | None,
) -> None:
    """Tick until ``stop_event``; ``wake`` None: the fixed clock.

    ``arrival_s()`` is the newest sample's arrival (monotonic s); ``on_tick_end(now,
    latency, compute, woken_by_sample)`` records the tick.
    """
    clock = DeadlineClock(period_s, time.monotonic(), phase_lock_offset_s)
    last_tick = time.monotonic()
    last_arrival = arrival_s()
    last_by_sample = True
    while not stop_event.is_set():
        if wake is None:
            deadline = clock.next_deadline()
            await _sleep_until(deadline, stop_event)
            now = time.monotonic()
            timing = clock.start_tick(now)
            latency, by_sample = timing.lateness_s, False
        else:
            # After a sample: wait up to 1.5 periods for the next; while predicting: 1 period.
            latest_s = last_tick + (1.5 if last_by_sample else 1.0) * period_s
            await _wait_for_sample(wake, latest_s, last_tick + 0.5 * period_s)
            now = time.monotonic()
            arrival = arrival_s()
            by_sample = arrival is not None and arrival != last_arrival
            latency = now - arrival if by_sample else 0.0
            last_arrival, last_by_sample = arrival, by_sample
        if stop_event.is_set():
            break
        tick(now)
        if wake is None and (odo := arrival_s()) is not None:
            clock.observe_arrival(odo)
        end = time.monotonic()
        last_tick = now
        on_tick_end(now, latency, end - now, by_sample)


async def _wait_for_sample(wake: OdometryWake, latest_s: float, earliest_s: float) -> None:
    """Until a new sample (not before ``earliest_s``) or ``latest_s``, whichever is first.
    A stop sets the wake too (``CompanionApp._on_signal``)."""
    remaining = earliest_s - time.monotonic()
    if remaining > 0.001:
        await asyncio.sleep(remaining)
    if not wake.event.is_set():
        remaining = latest_s - time.monotonic()
        if remaining > 0:
            # asyncio.timeout, not wait_for: no task of its own, one hop less per wake-up.
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(remaining):
                    await wake.event.wait()
    wake.event.clear()


async def _sleep_until(deadline: float, stop_event: asyncio.Event) -> None:
    # asyncio's timers have ~1 ms granularity (epoll): sleep coarse in the event loop (other
    # work runs meanwhile), then sleep precisely, then spin the last few hundred
    # microseconds, since waking a sleeping (virtual) CPU can take longer than that.
    remaining = deadline - time.monotonic()
    if remaining > COARSE_MARGIN_S + 0.0005:
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(stop_event.wait(), remaining - COARSE_MARGIN_S)
    remaining = deadline - time.monotonic() - SPIN_S
    if remaining > 0:
        time.sleep(remaining)
    while time.monotonic() < deadline:
        pass


@contextlib.contextmanager
def realtime_loop(priority: int | None):
    """What the loop runs under: no collector pauses mid-tick, a short GIL switch interval,
    and SCHED_FIFO when configured."""
    # The collector would otherwise pause whichever tick allocates past its threshold; it
    # runs right after a setpoint has left instead (``collect_after_tick``).
    gc.freeze()
    gc.disable()
    # MAVSDK's callback threads run Python too; a waiting loop must get the GIL back fast.
    sys.setswitchinterval(0.0001)
    set_realtime(priority)
    try:
        yield
    finally:
        gc.enable()


def collect_after_tick(ticks: int) -> None:
    gc.collect(2 if ticks % 2000 == 0 else 0)
