"""Real-time scheduling for every thread of the app, including threads started later.

``loop.realtime_priority`` puts the app under SCHED_FIFO, as systemd's CPUSchedulingPolicy
would. The loop thread alone is not enough: MAVSDK sends the setpoint and delivers odometry
from threads of its own, and on 2 shared cores the normal scheduler woke those up to 2 ms
late (period error p99 2.2 ms on the wire with the loop itself on time).

SCHED_RESET_ON_FORK keeps the perception child process at normal scheduling, but it resets
every *thread* started afterwards too (the kernel treats a thread like a child). Such a
thread is a priority inversion through the GIL: when it holds the GIL and a busy machine's
fair scheduler keeps it off the CPU, the FIFO loop waits for it. A CI run under load had a
filter step that took 478 ms doing nothing (status ``inactive``, 0 QP iterations) while one
of the app's 17 threads was SCHED_OTHER. Hence two measures:

- ``match_process_scheduling`` is the initializer of the app's executor (the threads that
  run blocking PX4 commands: engage, hold), so each starts with the main thread's policy;
- ``promote_new_threads`` is swept from the loop every ``SWEEP_TICKS`` for threads that
  libraries start on their own (multiprocessing's queue feeder, Zenoh's tx/rx threads)
  and says which it promoted.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

log = logging.getLogger("companion.realtime")
SWEEP_TICKS = 100  # about once a second at 100 Hz; a sweep is ~20 syscalls
_TASKS = Path("/proc/self/task")


def _policy(priority: int) -> tuple[int, os.sched_param]:
    return os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority)


def _thread_name(tid: int) -> str:
    """Python's name for its own threads (3.11 does not give it to the kernel), else the
    kernel's (a library's native thread)."""
    for thread in threading.enumerate():
        if thread.native_id == tid:
            return thread.name
    try:
        return (_TASKS / str(tid) / "comm").read_text().strip()
    except OSError:
        return "?"


def promote_new_threads(priority: int) -> list[str]:
    """Every thread of this process not yet SCHED_FIFO at ``priority`` is set so; returns
    ``"tid:name"`` of each thread changed (threads that end meanwhile are skipped)."""
    policy, param = _policy(priority)
    promoted = []
    for tid in sorted(int(t) for t in os.listdir(_TASKS)):
        with contextlib.suppress(ProcessLookupError):
            current = os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK
            if current == os.SCHED_FIFO and os.sched_getparam(tid).sched_priority == priority:
                continue
            os.sched_setscheduler(tid, policy, param)
            promoted.append(f"{tid}:{_thread_name(tid)}")
    return promoted


def set_realtime(priority: int | None) -> None:
    """SCHED_FIFO at ``priority`` for every thread now running (None: leave scheduling be).

    Called once every thread the loop needs is up (MAVSDK's, perception's receiver); a
    machine that refuses real-time scheduling gets a warning, not a fault."""
    if priority is None:
        return
    try:
        promote_new_threads(priority)
        log.info("event=realtime policy=SCHED_FIFO priority=%d", priority)
    except (OSError, AttributeError) as exc:
        log.warning("event=realtime_unavailable priority=%d error=%s", priority, exc)


def sweep_new_threads(priority: int | None) -> None:
    """``promote_new_threads`` from the loop: a thread found at normal scheduling is logged
    (name and tid), since it could have held the loop up until now."""
    if priority is None:
        return
    try:
        promoted = promote_new_threads(priority)
    except (OSError, AttributeError):
        return  # refused already at start, and logged then
    if promoted:
        log.info("event=realtime_thread_promoted threads=%s", ",".join(promoted))


def match_process_scheduling() -> None:
    """The calling thread takes the main thread's policy and priority (an executor's
    initializer: threads it starts after ``set_realtime`` would otherwise be SCHED_OTHER)."""
    main = os.getpid()
    with contextlib.suppress(OSError):
        policy = os.sched_getscheduler(main)
        if policy & ~os.SCHED_RESET_ON_FORK != os.SCHED_OTHER:
            os.sched_setscheduler(0, policy, os.sched_getparam(main))


def blocking_executor() -> ThreadPoolExecutor:
    """The executor for blocking PX4 commands, its threads scheduled like the loop's."""
    # As many workers as asyncio's own default executor: a Hold must not queue behind
    # engage requests that hang on a dead link.
    workers = min(32, (os.cpu_count() or 1) + 4)
    return ThreadPoolExecutor(
        max_workers=workers, thread_name_prefix="blocking", initializer=match_process_scheduling
    )
