"""The SITL tests drive the same processes as ``companion bench loop``."""

import json

from companion.sim.processes import (  # noqa: F401
    AppProcess,
    MockPx4Process,
    free_udp_port,
    udp_request,
    wait_until,
)


def logged_jumps(log: str, event: str) -> list[list[float]]:
    """The ``jump_ned_m`` of each ``event=<event>`` line of an app log (a reset's jump is
    measured against the last sample carried forward, so it is the drill's to about 1 cm)."""
    return [
        json.loads("[" + line.split("jump_ned_m=[")[1].split("]")[0] + "]")
        for line in log.splitlines()
        if f"event={event} " in line
    ]
