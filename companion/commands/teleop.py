"""``companion teleop``: the ground tool, a local joystick published as teleop over Zenoh."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

NAME = "teleop"
HELP = "ground tool: a local joystick published as teleop over Zenoh"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None, help="joystick mapping (teleop:)")
    parser.add_argument("--device", default=None, help="/dev/input/eventN or part of a name")
    parser.add_argument("--key", default=None, help="default: the config's teleop.zenoh.key")
    parser.add_argument(
        "--connect", nargs="*", default=None, help="the vehicle's endpoints (default: config's)"
    )
    parser.add_argument("--listen", nargs="*", default=None)
    parser.add_argument("--mode", choices=("peer", "client"), default=None)
    parser.add_argument(
        "--zenoh-config",
        default=None,
        help="Zenoh JSON5 with the ground station's certificate (default: the config's)",
    )
    parser.add_argument("--rate-hz", type=float, default=20.0)


def run(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    from ..teleop.ground import run_ground_teleop

    logging.basicConfig(level="INFO", format="%(asctime)s %(levelname)s %(name)s %(message)s")
    with contextlib.suppress(KeyboardInterrupt):
        return asyncio.run(run_ground_teleop(args))
    return 0
