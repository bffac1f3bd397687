"""The SITL tests drive the same processes as ``companion bench loop``."""

from companion.sim.processes import (  # noqa: F401
    AppProcess,
    MockPx4Process,
    free_udp_port,
    udp_request,
    wait_until,
)
