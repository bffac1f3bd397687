"""The fault latch: why the app sent the vehicle to Hold, and when an explicit engage clears it.

A fault (the odometry stale in flight, the loop stalled, overran or raised) commands Hold and
stays latched: the app never re-engages by itself. What clears it is an explicit engage (the
operator's request, the joystick's engage button, in ``pilot`` mode the pilot's Offboard
switch) made once the fault's cause is gone. While the cause persists the request is refused
and the log says which cause. (Before, a fault latched for the life of the process: the state
machine re-engaged only without a fault, and the fault was cleared only on re-engaging;
issue 13, item 8.)

========== =========================================================================
kind       its cause is gone when
========== =========================================================================
odometry   the odometry is usable again: fresh (within ``px4.odometry_timeout_s``)
           and finite
stall      the loop ticks again (an engage clears the watchdog's trip)
overrun    the last tick was on time (no overrun in a row)
exception  ``EXCEPTION_QUIET_TICKS`` ticks (1 s at 100 Hz) have run without one
========== =========================================================================
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass

log = logging.getLogger("companion.app")

EXCEPTION_QUIET_TICKS = 100


class FaultKind(enum.Enum):
    ODOMETRY = "odometry"
    STALL = "stall"
    OVERRUN = "overrun"
    EXCEPTION = "exception"


@dataclass(frozen=True)
class Health:
    """What the causes are judged on, this tick."""

    odometry_usable: bool
    consecutive_overruns: int
    ticks_since_exception: int


class FaultLatch:
    def __init__(self) -> None:
        self.reason: str | None = None
        self.kind: FaultKind | None = None

    def raise_fault(self, kind: FaultKind, reason: str) -> bool:
        """Latch the first fault; True if this one was latched (later ones only add to it)."""
        if self.reason is not None:
            return False
        self.kind, self.reason = kind, reason
        return True

    def cause_present(self, health: Health) -> bool:
        """Whether the latched fault's cause persists (the module docstring's table)."""
        if self.kind is None:
            return False
        if self.kind == FaultKind.ODOMETRY:
            return not health.odometry_usable
        if self.kind == FaultKind.OVERRUN:
            return health.consecutive_overruns > 0
        if self.kind == FaultKind.EXCEPTION:
            return health.ticks_since_exception < EXCEPTION_QUIET_TICKS
        return False  # a stall: this tick ran

    def clear(self, by: str) -> None:
        if self.reason is not None:
            log.warning("event=fault_cleared fault=%r by=%r", self.reason, by)
        self.kind, self.reason = None, None
