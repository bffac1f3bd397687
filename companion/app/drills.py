"""Fault drills (simulator links only, ``operator.allow_fault_injection``): what a hung
computation, a slow tick or a bug would do to the loop, on the operator's request.

They run at the top of a tick, where the real failure would strike.
"""

from __future__ import annotations

import time

from ..edges.operator import OperatorChannel


def run_tick_drills(operator: OperatorChannel) -> None:
    if operator.stall_request_s > 0.0:
        # Freeze the whole event loop, as a hung computation would.
        stall, operator.stall_request_s = operator.stall_request_s, 0.0
        time.sleep(stall)
    extra_s, count = operator.slow_ticks
    if count > 0:  # ticks that take longer than the period
        operator.slow_ticks = (extra_s, count - 1)
        time.sleep(extra_s)
    if operator.exception_requested:
        operator.exception_requested = False
        raise RuntimeError("injected fault (drill)")
