"""``companion actuation-lag ULOG``: a vehicle's rate-loop dead time and lag, fitted from its
PX4 ULog, as the value of ``px4.actuation_lag_s``. Exit 1 when no fit could be made."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NAME = "actuation-lag"
HELP = "a vehicle's rate-loop dead time and lag from its PX4 ULog: px4.actuation_lag_s"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("ulog", type=Path, help="a PX4 flight log (.ulg)")
    parser.add_argument("--json", type=Path, default=None, help="also write the fit here")


def run(args: argparse.Namespace) -> int:
    from ..analysis.actuation_lag import fit_axis, report
    from ..flightlog.ulog import RateLoopLogError, read_rate_loop

    try:
        series = read_rate_loop(args.ulog)
        fits = [fit_axis(axis, *arrays) for axis, arrays in series.items()]
    except (OSError, RateLoopLogError, ValueError) as exc:
        print(f"error: {args.ulog}: {exc}", file=sys.stderr)
        return 2
    text, data = report(fits, args.ulog.name)
    print(text)
    if args.json is not None:
        args.json.write_text(json.dumps(data, indent=2) + "\n")
    return 0 if data["actuation_lag_s"] is not None else 1
