"""``companion check-config FILE``: validate a configuration, on this machine too (exit 2)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "check-config"
HELP = "validate a configuration file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path)


def run(args: argparse.Namespace) -> int:
    from ..config import ConfigError, load_settings
    from ..host_checks import host_errors
    from .options import refuse_host_errors

    try:
        params = load_settings(args.file)
        refuse_host_errors(args.file, host_errors(params.settings))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    s = params.settings
    print(
        f"{args.file}: valid (mass {s.vehicle.mass_kg} kg, eps {s.cbf.eps_m} m, "
        f"loop {s.loop.rate_hz:g} Hz)"
    )
    return 0
