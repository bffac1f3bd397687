"""``companion plot LOG``: the paper-style figures from a flight log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "plot"
HELP = "draw the paper-style figures from a flight log"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="an MCAP flight log")
    parser.add_argument("--out", type=Path, default=None, help="folder (default: the log's)")


def run(args: argparse.Namespace) -> int:
    from ..analysis.plots import plot_log
    from ..flightlog.log import read_log

    if not args.log.is_file():
        print(f"error: no flight log at {args.log}", file=sys.stderr)
        return 2
    try:
        paths = plot_log(read_log(args.log), args.out or args.log.parent, args.log.stem)
    except ValueError as exc:
        print(f"error: {args.log}: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    return 0
