"""``companion bench TARGET``: the benchmarks. Each prints a table and writes JSON; none is
a timed assertion (the machines are shared: compare side by side in one run)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "bench"
HELP = "benchmarks (print tables, write JSON)"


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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..bench.cbf_bench import DEFAULT_SIZES

    bench_targets = parser.add_subparsers(dest="target", required=True)
    cbf = bench_targets.add_parser(
        "cbf", help="Table I of the paper: composition and full filter step vs N"
    )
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

    loop = bench_targets.add_parser(
        "loop", help="the app against the mocked PX4: latency, jitter, compute, CPU"
    )
    loop.add_argument(
        "--autopilot",
        action="append",
        choices=["mock", "px4", "px4-gps"],
        default=None,
        help="fly this autopilot (repeat, side by side; px4-gps: SIH's GPS profile): hover, "
        "step, latency on the wire, judged on the simulator's truth; --seconds is the hover",
    )
    loop.add_argument("--rates", type=float, nargs="+", default=[100.0, 250.0])
    loop.add_argument("--seconds", type=float, default=20.0, help="measurement window per rate")
    loop.add_argument("--json", type=Path, default=Path("bench-results/loop.json"))
    loop.add_argument(
        "--phase-lock-offset-s",
        type=lambda text: None if text == "none" else float(text),
        default=0.0003,
        help="tick this long after odometry arrives ('none': free-running deadlines)",
    )
    loop.add_argument(
        "--with-clouds",
        action="store_true",
        help="also stream simulated OS0-64 clouds at 10 Hz into the app's perception",
    )
    loop.add_argument(
        "--foxglove",
        action="store_true",
        help="fly each rate three ways, side by side: no flight log, the flight log (with "
        "Foxglove's messages), and the log served live to a subscribed Foxglove client",
    )
    loop.add_argument(
        "--realtime-priority",
        type=lambda text: None if text == "none" else int(text),
        default=None,
        help="SCHED_FIFO priority for the app's loop thread ('none': normal scheduling)",
    )

    sim_bench = bench_targets.add_parser(
        "sim", help="fast-mode cost per simulated second, per simulated LiDAR, side by side"
    )
    sim_bench.add_argument("--scenarios", nargs="+", default=["hallway", "forest"])
    sim_bench.add_argument("--lidars", nargs="+", default=None, help="BEAMSxCOLUMNS each")
    sim_bench.add_argument("--duration-s", type=float, default=20.0)
    sim_bench.add_argument("--json", type=Path, default=Path("bench-results/sim.json"))
    sim_bench.add_argument(
        "--target-speedup", type=float, default=20.0, help="real time per core to budget for"
    )
    perception = bench_targets.add_parser("perception", help="the scan pipeline per scan")
    perception.add_argument("--scans", type=int, default=60)
    perception.add_argument(
        "--loop-seconds",
        type=float,
        default=15.0,
        help="measurement window per loop case while clouds stream (0: skip the loop)",
    )
    perception.add_argument("--json", type=Path, default=Path("bench-results/perception.json"))
    soak = bench_targets.add_parser(
        "soak", help="the app flown for long with garbage thrown at it: memory and handles"
    )
    soak.add_argument("--minutes", type=float, default=30.0)
    soak.add_argument("--sample-s", type=float, default=10.0)
    soak.add_argument("--garbage-every-s", type=float, default=10.0)
    soak.add_argument("--max-growth", type=float, default=0.10, help="over the second half")
    soak.add_argument("--json", type=Path, default=Path("bench-results/soak.json"))


def run(args: argparse.Namespace) -> int:
    if args.target == "cbf":
        from ..bench import cbf_bench

        cbf_bench.main(args.sizes, args.quick, not args.no_torch, args.json, args.torch_threads)
        return 0
    if args.target == "loop" and args.autopilot:
        from ..bench import autopilot_bench

        json_path = args.json
        if json_path == Path("bench-results/loop.json"):
            json_path = Path("bench-results/autopilots.json")
        autopilot_bench.main(args.autopilot, args.seconds, json_path)
        return 0
    if args.target == "loop":
        from ..bench import loop_bench

        loop_bench.main(
            tuple(args.rates), args.seconds, args.json, args.phase_lock_offset_s,
            args.realtime_priority, args.with_clouds, args.foxglove,
        )  # fmt: skip
        return 0
    if args.target == "sim":
        from ..bench import sim_bench

        sim_bench.main(
            args.scenarios, args.lidars or list(sim_bench.DEFAULT_LIDARS), args.duration_s,
            args.json, target_speedup=args.target_speedup,
        )  # fmt: skip
        return 0
    if args.target == "soak":
        from ..bench import soak_bench

        result = soak_bench.main(
            args.minutes, args.sample_s, args.garbage_every_s, args.max_growth, args.json
        )
        return 0 if result["bounded"] and result["recovered"] else 1
    from ..bench import perception_bench

    perception_bench.main(args.scans, args.json, args.loop_seconds)
    return 0
