"""The ``companion`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of integers: {text}"
        ) from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError("obstacle counts must be >= 1")
    return sizes


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="companion", description="Composite-CBF safety filter for PX4 quadrotors."
    )
    parser.add_argument("--version", action="version", version=f"companion {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    bench = commands.add_parser("bench", help="benchmarks (print tables, write JSON)")
    bench_targets = bench.add_subparsers(dest="target", required=True)
    cbf = bench_targets.add_parser(
        "cbf", help="Table I of the paper: composition and full filter step vs N"
    )
    from .bench.cbf_bench import DEFAULT_SIZES

    cbf.add_argument(
        "--sizes",
        type=_sizes,
        default=DEFAULT_SIZES,
        help="comma-separated obstacle counts (default: %(default)s)",
    )
    cbf.add_argument("--quick", action="store_true", help="10x fewer calls (smoke run)")
    cbf.add_argument("--no-torch", action="store_true", help="skip the PyTorch comparison")
    cbf.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="intra-op threads for torch (default 1, like the numpy core)",
    )
    cbf.add_argument(
        "--json",
        type=Path,
        default=Path("bench-results/cbf.json"),
        help="where to write the results (default: %(default)s)",
    )

    check = commands.add_parser("check-config", help="validate a configuration file")
    check.add_argument("file", type=Path)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "bench" and args.target == "cbf":
        from .bench import cbf_bench

        cbf_bench.main(args.sizes, args.quick, not args.no_torch, args.json, args.torch_threads)
        return 0
    if args.command == "check-config":
        from .config import ConfigError, load_settings

        try:
            params = load_settings(args.file)
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        s = params.settings
        print(
            f"{args.file}: valid (mass {s.vehicle.mass_kg} kg, eps {s.cbf.eps_m} m, "
            f"loop {s.loop.rate_hz:g} Hz)"
        )
        return 0
    raise AssertionError(f"unhandled command {args.command}")  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
