"""``companion mock-px4``: the mocked PX4 autopilot (simulation), speaking MAVLink to the app
and JSON to the test harness."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys

NAME = "mock-px4"
HELP = "run the mocked PX4 autopilot (simulation)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mavlink-port", type=int, required=True, help="the app's udpin port")
    parser.add_argument("--control-port", type=int, required=True, help="JSON control socket")
    parser.add_argument("--hover-throttle", type=float, default=0.5)
    parser.add_argument("--mass-kg", type=float, default=2.58, help="the true mass")
    parser.add_argument("--wind", type=float, nargs=3, default=(0.0, 0.0, 0.0))
    parser.add_argument("--gust-std", type=float, default=0.0)
    parser.add_argument("--odometry-noise-m", type=float, default=0.0)
    parser.add_argument("--odometry-delay-s", type=float, default=0.0)
    # default: the lags identified on PX4 SITL (sim/vehicle.py's VehicleConfig)
    parser.add_argument("--rate-time-constant-s", type=float, default=None)
    parser.add_argument("--rate-delay-s", type=float, default=None)
    parser.add_argument("--motor-time-constant-s", type=float, default=None)
    parser.add_argument("--duration-s", type=float, default=None)
    parser.add_argument(
        "--estimator-ready-s", type=float, default=4.0, help="arming denied until then (PX4's EKF)"
    )
    parser.add_argument(
        "--stall-every-s", type=float, default=None, help="mean time between stalls"
    )
    parser.add_argument("--stall-s", type=float, default=0.1, help="how long the simulator stalls")
    parser.add_argument("--odometry-height-bias-m", type=float, default=0.0)
    parser.add_argument(
        "--estimator",
        choices=("none", "sih", "external"),
        default="none",
        help="sih: the estimate drifts as PX4's EKF did on SIH (sim/estimator_error.py); "
        "external: it follows the companion's ODOMETRY (sim/vision_estimator.py)",
    )
    parser.add_argument("--ev-delay-s", type=float, default=0.03, help="EKF2_EV_DELAY")
    parser.add_argument("--thrust-curve-factor", type=float, default=0.3)
    parser.add_argument(
        "--start", type=float, nargs=2, default=(0.0, 0.0), metavar=("NORTH", "EAST")
    )
    parser.add_argument("--start-yaw-deg", type=float, default=0.0)
    parser.add_argument(
        "--usb-ids",
        type=lambda v: int(v, 0),
        nargs=2,
        default=(0, 0),
        metavar=("VENDOR", "PRODUCT"),
        help="AUTOPILOT_VERSION's USB ids (PX4 SITL: 0 0; a Pixhawk 6X: 0x3185 0x0035)",
    )
    parser.add_argument("--nice", type=int, default=0, help="lower the mock's CPU priority")
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=None,
        help="SCHED_FIFO for the mock: PX4 has a processor and an RTOS of its own, and a "
        "benchmark of the app must not measure the mock's starvation on shared cores",
    )


def run(args: argparse.Namespace) -> int:
    from ..sim.mock_px4 import MockConfig, MockPX4
    from ..sim.vehicle import VehicleConfig

    lags = {
        name: getattr(args, name)
        for name in ("rate_time_constant_s", "rate_delay_s", "motor_time_constant_s")
        if getattr(args, name) is not None
    }
    vehicle = VehicleConfig(
        mass_kg=args.mass_kg,
        hover_throttle=args.hover_throttle,
        wind_ned_m_s=tuple(args.wind),
        gust_std_m_s=args.gust_std,
        thrust_curve_factor=args.thrust_curve_factor,
        **lags,
    )
    config = MockConfig(
        mavlink_port=args.mavlink_port,
        control_port=args.control_port,
        vehicle=vehicle,
        odometry_noise_m=args.odometry_noise_m,
        odometry_delay_s=args.odometry_delay_s,
        duration_s=args.duration_s,
        start_north_east_m=tuple(args.start),
        start_yaw_rad=math.radians(args.start_yaw_deg),
        usb_ids=tuple(args.usb_ids),
        estimator_ready_s=args.estimator_ready_s,
        stall_every_s=args.stall_every_s,
        stall_s=args.stall_s,
        odometry_height_bias_m=args.odometry_height_bias_m,
        estimator=args.estimator,
        ev_delay_s=args.ev_delay_s,
    )
    mock = MockPX4(config)
    import os
    import signal

    # On the vehicle PX4 has a processor of its own; on a test machine the mock shares the
    # app's cores, and must not be what makes the app's loop late.
    with contextlib.suppress(OSError):
        os.nice(args.nice)
    if args.realtime_priority is not None:  # before run() starts the receive thread
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    with contextlib.suppress(KeyboardInterrupt):
        mock.run()
    return 0
