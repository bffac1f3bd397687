"""The ``companion`` command line: a dispatcher over ``commands/``, one module a command."""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .native_threads import limit_native_threads


def build_parser() -> argparse.ArgumentParser:
    from .commands import COMMANDS

    parser = argparse.ArgumentParser(
        prog="companion", description="Composite-CBF safety filter for PX4 quadrotors."
    )
    parser.add_argument("--version", action="version", version=f"companion {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        sub = subparsers.add_parser(command.NAME, help=command.HELP)
        command.add_arguments(sub)
        sub.set_defaults(handler=command.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    limit_native_threads()  # before numpy or Open3D loads; inherited by every child process
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
