"""Every thread of the app under SCHED_FIFO, also those started after the loop went real-time
(``companion/app/realtime.py``). Run in a child process: pytest itself stays normal."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from companion.bench.perception_bench import realtime_available

pytestmark = pytest.mark.skipif(not realtime_available(), reason="needs SCHED_FIFO (root)")

SCRIPT = textwrap.dedent(
    """
    import json, os, threading
    from companion.app.realtime import blocking_executor, promote_new_threads, set_realtime

    def policy(tid=0):
        return os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK

    executor = blocking_executor()
    executor.submit(lambda: None).result()  # a thread started before real-time
    set_realtime(7)
    out = {"main": policy()}
    release = threading.Event()
    ready = threading.Event()
    tid = []

    def later():
        tid.append(threading.get_native_id())
        ready.set()
        release.wait()

    thread = threading.Thread(target=later, name="late-thread")
    thread.start()
    ready.wait()
    out["late_before"] = policy(tid[0])
    # Two blocking calls at once: the second needs a thread the executor starts now.
    gate = threading.Event()
    first = executor.submit(gate.wait)
    out["executor_new"] = executor.submit(lambda: policy()).result()
    gate.set()
    first.result()
    out["executor_priority"] = executor.submit(
        lambda: os.sched_getparam(0).sched_priority).result()
    out["promoted"] = promote_new_threads(7)
    out["late_after"] = policy(tid[0])
    out["again"] = promote_new_threads(7)
    release.set()
    thread.join()
    print(json.dumps(out))
    """
)


def test_threads_started_after_the_loop_went_real_time_are_made_fifo():
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60, check=True
    )
    import json

    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["main"] == os.SCHED_FIFO
    # The kernel resets a thread started under SCHED_RESET_ON_FORK: this is the inversion.
    assert out["late_before"] == os.SCHED_OTHER
    # The executor's threads take the loop's policy and priority as they start.
    assert out["executor_new"] == os.SCHED_FIFO
    assert out["executor_priority"] == 7
    # The sweep finds the late thread by name, once.
    assert [p.split(":", 1)[1] for p in out["promoted"]] == ["late-thread"]
    assert out["late_after"] == os.SCHED_FIFO
    assert out["again"] == []
