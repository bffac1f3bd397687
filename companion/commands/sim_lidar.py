"""``companion sim-lidar``: the simulated OS0-64, ray-cast in a scene, publishing PointCloud2
over Zenoh as ouster-ros does through zenoh-bridge-ros2dds."""

from __future__ import annotations

import argparse
import contextlib

NAME = "sim-lidar"
HELP = "simulated OS0-64 publishing over Zenoh"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", required=True, help="scene YAML (boxes, cylinders, planes)")
    parser.add_argument("--mock-control-port", type=int, required=True)
    parser.add_argument("--key", default="ouster/points")
    parser.add_argument("--listen", nargs="*", default=[], help="zenoh endpoints, tcp/host:port")
    parser.add_argument("--connect", nargs="*", default=[])
    parser.add_argument("--rate-hz", type=float, default=10.0)
    parser.add_argument("--zenoh-config", default="", help="Zenoh JSON5 (TLS: lidar-bridge)")
    parser.add_argument(
        "--nice",
        type=int,
        default=5,
        help="lower its CPU priority: on a test machine it shares the app's cores",
    )


def run(args: argparse.Namespace) -> int:
    import os

    from ..sim.lidar_publisher import run as run_lidar

    # Below the app, but not SCHED_IDLE: the sensor it stands in for has hardware of its
    # own, and on a busy machine an idle-class LiDAR was starved (3 scans in 40 s).
    with contextlib.suppress(OSError):
        os.nice(args.nice)
    with contextlib.suppress(KeyboardInterrupt):
        run_lidar(
            args.scene, args.mock_control_port, args.key, args.listen, args.connect,
            args.rate_hz, zenoh_config_file=args.zenoh_config,
        )  # fmt: skip
    return 0
