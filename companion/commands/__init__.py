"""The ``companion`` subcommands, one module each (as pyulog has one per command).

Each module has ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int`` (the
exit code); ``cli.py`` builds the parser from ``COMMANDS`` and calls the one asked for. A
module imports what its command needs inside ``run``: ``companion --help`` loads none of it.
"""

from __future__ import annotations

from . import (
    actuation_lag,
    bench,
    campaign,
    check_config,
    make_certs,
    mock_px4,
    plot,
    run,
    sim,
    sim_lidar,
    sim_odometry,
    teleop,
)

COMMANDS = (
    run,
    check_config,
    sim,
    campaign,
    bench,
    mock_px4,
    sim_lidar,
    sim_odometry,
    teleop,
    plot,
    actuation_lag,
    make_certs,
)
