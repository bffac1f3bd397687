"""``companion sim-odometry``: a simulated LiDAR-inertial odometry from the simulator's truth,
publishing nav_msgs/Odometry over Zenoh (sim/odometry_publisher.py)."""

from __future__ import annotations

import argparse
import contextlib

NAME = "sim-odometry"
HELP = "simulated LiDAR-inertial odometry publishing over Zenoh"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--truth-control-port", type=int, required=True,
                        help="the mock's (or PX4 SITL harness's) status socket")  # fmt: skip
    parser.add_argument("--key", default="odometry")
    parser.add_argument("--listen", nargs="*", default=[], help="zenoh endpoints, tcp/host:port")
    parser.add_argument("--connect", nargs="*", default=[])
    parser.add_argument("--control-port", type=int, default=None, help="drills: dropout, jump")
    parser.add_argument("--rate-hz", type=float, default=50.0)
    parser.add_argument("--latency-s", type=float, default=0.03)
    parser.add_argument("--noise-m", type=float, default=0.015)
    parser.add_argument("--drift-per-m", type=float, default=0.003)
    parser.add_argument("--dropout-every-s", type=float, default=None)
    parser.add_argument("--jump-every-s", type=float, default=None)
    parser.add_argument("--zenoh-config", default="")


def run(args: argparse.Namespace) -> int:
    from ..sim.odometry_publisher import OdometryErrors
    from ..sim.odometry_publisher import run as run_odometry

    errors = OdometryErrors(
        noise_m=args.noise_m, drift_per_m=args.drift_per_m, latency_s=args.latency_s,
        rate_hz=args.rate_hz, dropout_every_s=args.dropout_every_s,
        jump_every_s=args.jump_every_s,
    )  # fmt: skip
    with contextlib.suppress(KeyboardInterrupt):
        run_odometry(
            args.truth_control_port, args.key, args.listen, args.connect, errors,
            args.control_port, zenoh_config_file=args.zenoh_config,
        )  # fmt: skip
    return 0
