"""The ``companion`` command line."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path

from . import __version__
from .native_threads import limit_native_threads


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

    loop = bench_targets.add_parser(
        "loop", help="the app against the mocked PX4: latency, jitter, compute, CPU"
    )
    loop.add_argument(
        "--autopilot",
        action="append",
        choices=["mock", "px4"],
        default=None,
        help="fly this autopilot (repeat for both, side by side): hover, step, latency on the "
        "wire, judged on the simulator's truth; --seconds is the hover",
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

    check = commands.add_parser("check-config", help="validate a configuration file")
    check.add_argument("file", type=Path)

    run = commands.add_parser("run", help="run the safety filter against PX4 (the service)")
    run.add_argument("--config", type=Path, default=None, help="YAML configuration file")
    run.add_argument("--log-level", default="INFO")
    _add_foxglove_argument(run)

    mock = commands.add_parser("mock-px4", help="run the mocked PX4 autopilot (simulation)")
    mock.add_argument("--mavlink-port", type=int, required=True, help="the app's udpin port")
    mock.add_argument("--control-port", type=int, required=True, help="JSON control socket")
    mock.add_argument("--hover-throttle", type=float, default=0.5)
    mock.add_argument("--mass-kg", type=float, default=2.58, help="the true mass")
    mock.add_argument("--wind", type=float, nargs=3, default=(0.0, 0.0, 0.0))
    mock.add_argument("--gust-std", type=float, default=0.0)
    mock.add_argument("--odometry-noise-m", type=float, default=0.0)
    mock.add_argument("--odometry-delay-s", type=float, default=0.0)
    # default: the lags identified on PX4 SITL (sim/vehicle.py's VehicleConfig)
    mock.add_argument("--rate-time-constant-s", type=float, default=None)
    mock.add_argument("--rate-delay-s", type=float, default=None)
    mock.add_argument("--motor-time-constant-s", type=float, default=None)
    mock.add_argument("--duration-s", type=float, default=None)
    mock.add_argument(
        "--estimator-ready-s", type=float, default=4.0, help="arming denied until then (PX4's EKF)"
    )
    mock.add_argument("--stall-every-s", type=float, default=None, help="mean time between stalls")
    mock.add_argument("--stall-s", type=float, default=0.1, help="how long the simulator stalls")
    mock.add_argument("--odometry-height-bias-m", type=float, default=0.0)
    mock.add_argument(
        "--estimator",
        choices=("none", "sih"),
        default="none",
        help="sih: the estimate drifts as PX4's EKF did on SIH (sim/estimator_error.py)",
    )
    mock.add_argument("--thrust-curve-factor", type=float, default=0.3)
    mock.add_argument("--start", type=float, nargs=2, default=(0.0, 0.0), metavar=("NORTH", "EAST"))
    mock.add_argument("--start-yaw-deg", type=float, default=0.0)
    mock.add_argument(
        "--usb-ids",
        type=lambda v: int(v, 0),
        nargs=2,
        default=(0, 0),
        metavar=("VENDOR", "PRODUCT"),
        help="AUTOPILOT_VERSION's USB ids (PX4 SITL: 0 0; a Pixhawk 6X: 0x3185 0x0035)",
    )
    mock.add_argument("--nice", type=int, default=0, help="lower the mock's CPU priority")
    mock.add_argument(
        "--realtime-priority",
        type=int,
        default=None,
        help="SCHED_FIFO for the mock: PX4 has a processor and an RTOS of its own, and a "
        "benchmark of the app must not measure the mock's starvation on shared cores",
    )

    lidar = commands.add_parser("sim-lidar", help="simulated OS0-64 publishing over Zenoh")
    lidar.add_argument("--scene", required=True, help="scene YAML (boxes, cylinders, planes)")
    lidar.add_argument("--mock-control-port", type=int, required=True)
    lidar.add_argument("--key", default="ouster/points")
    lidar.add_argument("--listen", nargs="*", default=[], help="zenoh endpoints, tcp/host:port")
    lidar.add_argument("--connect", nargs="*", default=[])
    lidar.add_argument("--rate-hz", type=float, default=10.0)
    lidar.add_argument("--zenoh-config", default="", help="Zenoh JSON5 (TLS: lidar-bridge)")
    lidar.add_argument(
        "--nice",
        type=int,
        default=5,
        help="lower its CPU priority: on a test machine it shares the app's cores",
    )
    sim = commands.add_parser(
        "sim", help="fly a scenario: mock PX4, simulated LiDAR, scripted operator, the real app"
    )
    sim.add_argument(
        "scenario", nargs="?", help="a built-in scenario (hallway, forest, ...) or a YAML file"
    )
    sim.add_argument(
        "--draw", default=None, help="re-fly one draw of a campaign: CAMPAIGN_JSON:K (its index)"
    )
    sim.add_argument("--out", type=Path, default=None, help="output folder (default sim-results/)")
    sim.add_argument("--no-filter", action="store_true", help="send u_ref unfiltered (compare)")
    sim.add_argument("--duration-s", type=float, default=None, help="override the duration")
    sim.add_argument("--no-figures", action="store_true")
    sim.add_argument(
        "--autopilot",
        choices=["mock", "px4"],
        default="mock",
        help="fly the mocked PX4, or PX4 SITL with SIH (../shared/px4-sitl or "
        "COMPANION_PX4_SITL); the truth then comes from SIH",
    )
    sim.add_argument(
        "--fast", action="store_true", help="one process on a simulated clock (no sockets)"
    )
    _add_lidar_argument(sim)
    _add_foxglove_argument(sim)

    campaign = commands.add_parser(
        "campaign", help="randomised runs of scenarios, with the filter and without it"
    )
    campaign.add_argument("scenarios", nargs="*", help="built-in names or YAML files")
    campaign.add_argument(
        "--worlds",
        choices=["random"],
        default=None,
        help="fly --runs generated worlds (rooms, corridors, forests, poles and wires) instead",
    )
    campaign.add_argument("--runs", type=int, default=5, help="random draws per scenario")
    campaign.add_argument("--jobs", type=int, default=1, help="runs flown at once")
    campaign.add_argument("--seed", type=int, default=0)
    campaign.add_argument("--duration-s", type=float, default=None)
    campaign.add_argument("--no-unfiltered", action="store_true", help="skip the runs without")
    campaign.add_argument("--out", type=Path, default=None)
    campaign.add_argument(
        "--resume",
        action="store_true",
        help="go on with the campaign in --out: its finished runs (runs.jsonl) are not flown again",
    )
    campaign.add_argument(
        "--fast", action="store_true", help="one process per run on a simulated clock"
    )
    campaign.add_argument(
        "--scheduler",
        default=None,
        help="fast runs on this Dask cluster (tcp://HOST:8786) instead of a local one",
    )
    campaign.add_argument(
        "--autopilot",
        choices=["mock", "px4"],
        default="mock",
        help="full runs against the mocked PX4 or PX4 SITL (each run a PX4 of its own; judged "
        "by SIH's truth; the draws' wind and mass do not apply there)",
    )
    campaign.add_argument(
        "--start-clearance-m",
        type=float,
        default=1.0,
        help="each drawn start's distance from every surface (default %(default)s m)",
    )
    _add_lidar_argument(campaign)

    certs = commands.add_parser(
        "make-certs", help="a CA and certificates for the Zenoh links (mutual TLS, ACL names)"
    )
    certs.add_argument("directory", type=Path, help="e.g. /etc/companion/tls")
    certs.add_argument(
        "--vehicle-host",
        nargs="+",
        default=["localhost", "127.0.0.1"],
        help="the names/addresses the ground station connects to the vehicle by",
    )
    certs.add_argument("--days", type=int, default=825)

    plot = commands.add_parser("plot", help="draw the paper-style figures from a flight log")
    plot.add_argument("log", type=Path, help="an MCAP flight log")
    plot.add_argument("--out", type=Path, default=None, help="folder (default: the log's)")

    lag = commands.add_parser(
        "actuation-lag",
        help="a vehicle's rate-loop dead time and lag from its PX4 ULog: px4.actuation_lag_s",
    )
    lag.add_argument("ulog", type=Path, help="a PX4 flight log (.ulg)")
    lag.add_argument("--json", type=Path, default=None, help="also write the fit here")

    teleop = commands.add_parser(
        "teleop", help="ground tool: a local joystick published as teleop over Zenoh"
    )
    teleop.add_argument("--config", type=Path, default=None, help="joystick mapping (teleop:)")
    teleop.add_argument("--device", default=None, help="/dev/input/eventN or part of a name")
    teleop.add_argument("--key", default=None, help="default: the config's teleop.zenoh.key")
    teleop.add_argument(
        "--connect", nargs="*", default=None, help="the vehicle's endpoints (default: config's)"
    )
    teleop.add_argument("--listen", nargs="*", default=None)
    teleop.add_argument("--mode", choices=("peer", "client"), default=None)
    teleop.add_argument(
        "--zenoh-config",
        default=None,
        help="Zenoh JSON5 with the ground station's certificate (default: the config's)",
    )
    teleop.add_argument("--rate-hz", type=float, default=20.0)
    return parser


def _add_lidar_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--lidar",
        default=None,
        help="simulated LiDAR BEAMSxCOLUMNS (default the scenario's, an OS0-64 at 1024); "
        "coarser is cheaper: see companion bench sim",
    )


def main(argv: list[str] | None = None) -> int:
    limit_native_threads()  # before numpy or Open3D loads; inherited by every child process
    args = build_parser().parse_args(argv)
    if args.command == "bench" and args.target == "cbf":
        from .bench import cbf_bench

        cbf_bench.main(args.sizes, args.quick, not args.no_torch, args.json, args.torch_threads)
        return 0
    if args.command == "bench" and args.target == "loop" and args.autopilot:
        from .bench import autopilot_bench

        json_path = args.json
        if json_path == Path("bench-results/loop.json"):
            json_path = Path("bench-results/autopilots.json")
        autopilot_bench.main(args.autopilot, args.seconds, json_path)
        return 0
    if args.command == "bench" and args.target == "loop":
        from .bench import loop_bench

        loop_bench.main(
            tuple(args.rates),
            args.seconds,
            args.json,
            args.phase_lock_offset_s,
            args.realtime_priority,
            args.with_clouds,
            args.foxglove,
        )
        return 0
    if args.command == "bench" and args.target == "sim":
        from .bench import sim_bench

        sim_bench.main(
            args.scenarios, args.lidars or list(sim_bench.DEFAULT_LIDARS), args.duration_s,
            args.json, target_speedup=args.target_speedup,
        )  # fmt: skip
        return 0
    if args.command == "bench" and args.target == "soak":
        from .bench import soak_bench

        result = soak_bench.main(
            args.minutes, args.sample_s, args.garbage_every_s, args.max_growth, args.json
        )
        return 0 if result["bounded"] and result["recovered"] else 1
    if args.command == "bench" and args.target == "perception":
        from .bench import perception_bench

        perception_bench.main(args.scans, args.json, args.loop_seconds)
        return 0
    if args.command == "check-config":
        from .config import ConfigError, load_settings
        from .host_checks import host_errors

        try:
            params = load_settings(args.file)
            _refuse_host_errors(args.file, host_errors(params.settings))
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        s = params.settings
        print(
            f"{args.file}: valid (mass {s.vehicle.mass_kg} kg, eps {s.cbf.eps_m} m, "
            f"loop {s.loop.rate_hz:g} Hz)"
        )
        return 0
    if args.command == "run":
        return _run(args)
    if args.command == "mock-px4":
        return _mock(args)
    if args.command == "sim-lidar":
        import os

        from .sim.lidar_publisher import run as run_lidar

        # Below the app, but not SCHED_IDLE: the sensor it stands in for has hardware of its
        # own, and on a busy machine an idle-class LiDAR was starved (3 scans in 40 s).
        with contextlib.suppress(OSError):
            os.nice(args.nice)
        with contextlib.suppress(KeyboardInterrupt):
            run_lidar(
                args.scene,
                args.mock_control_port,
                args.key,
                args.listen,
                args.connect,
                args.rate_hz,
                zenoh_config_file=args.zenoh_config,
            )
        return 0
    if args.command == "sim":
        return _sim(args)
    if args.command == "plot":
        return _plot(args)
    if args.command == "actuation-lag":
        return _actuation_lag(args)
    if args.command == "campaign":
        return _campaign(args)
    if args.command == "teleop":
        return _teleop(args)
    if args.command == "make-certs":
        from .security.certs import make_certificates

        if (args.directory / "ca.key").exists():
            print(
                f"error: {args.directory} already holds a CA; refusing to replace it",
                file=sys.stderr,
            )
            return 2
        for path in make_certificates(args.directory, args.vehicle_host, args.days):
            print(f"wrote {path}")
        return 0
    raise AssertionError(f"unhandled command {args.command}")  # pragma: no cover


def _add_foxglove_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--foxglove-live",
        metavar="[HOST:]PORT",
        default=None,
        help="serve the flight log's channels live to Foxglove (ws://HOST:PORT; HOST defaults "
        "to 127.0.0.1; subscribe only); the config's foxglove_live section does the same",
    )


def _foxglove_live(value: str | None) -> dict | None:
    """``[HOST:]PORT`` as the config's ``foxglove_live`` section (ValueError if malformed)."""
    if value is None:
        return None
    host, _, port = value.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"--foxglove-live {value!r}: expected [HOST:]PORT")
    return {"enabled": True, "host": host.strip("[]") or "127.0.0.1", "port": int(port)}


def _sim(args: argparse.Namespace) -> int:
    import time

    from .sim.run_sim import format_summary, run_scenario
    from .sim.scenario import LidarSpec, ScenarioError, load_scenario

    if (args.scenario is None) == (args.draw is None):
        print("error: give a scenario or --draw CAMPAIGN_JSON:K", file=sys.stderr)
        return 2
    try:
        if args.draw is not None:
            from .sim.campaign import load_draw

            scenario = load_draw(args.draw)
        else:
            scenario = load_scenario(args.scenario)
        lidar = None if args.lidar is None else LidarSpec.parse(args.lidar)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.duration_s is not None:
        scenario = scenario.with_changes(duration_s=args.duration_s)
    try:
        live = _foxglove_live(args.foxglove_live)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if live is not None:
        scenario = scenario.with_changes(app={**scenario.app, "foxglove_live": live})
    if lidar is not None:
        scenario = scenario.with_changes(lidar=lidar)
    out = args.out or Path("sim-results") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if args.fast and args.autopilot != "mock":
        print("error: --fast flies its own in-process autopilot, not PX4", file=sys.stderr)
        return 2
    if args.autopilot == "px4":
        from .sim.px4_sitl import find_px4_sitl

        if find_px4_sitl() is None:
            print("error: no PX4 SITL (../shared/px4-sitl, or COMPANION_PX4_SITL)", file=sys.stderr)
            return 2
    if args.fast:
        from .analysis.plots import plot_log
        from .flightlog.log import read_log
        from .sim.fast import run_fast

        summary = run_fast(scenario, out, not args.no_filter)
        if not args.no_figures:
            figures = plot_log(read_log(summary["flight_log"]), out, scenario.name)
            summary["figures"] = [str(p) for p in figures]
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
    else:
        summary = run_scenario(
            scenario, out, not args.no_filter, figures=not args.no_figures,
            autopilot=args.autopilot,
        )  # fmt: skip
    print(format_summary(summary))
    print(f"  summary              {out / 'summary.json'}")
    # Only a run that flew its scenario and kept eps is a success; void is a failure too.
    return 0 if summary["verdict"] == "pass" else 1


def _campaign(args: argparse.Namespace) -> int:
    import time

    from .sim.campaign import (
        Randomisation,
        format_table,
        format_throughput,
        format_worst,
        run_campaign,
    )
    from .sim.scenario import LidarSpec, ScenarioError, load_scenario

    if bool(args.scenarios) == (args.worlds is not None):
        print("error: give scenarios or --worlds random, not both or neither", file=sys.stderr)
        return 2
    try:
        if args.worlds is not None:
            from .sim.worlds import generate_world, world_seeds

            scenarios = [generate_world(seed) for seed in world_seeds(args.seed, args.runs)]
        else:
            scenarios = [load_scenario(name) for name in args.scenarios]
        if args.lidar is not None:
            lidar = LidarSpec.parse(args.lidar)
            scenarios = [s.with_changes(lidar=lidar) for s in scenarios]
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.runs < 1 or args.jobs < 1:
        print("error: --runs and --jobs must be >= 1", file=sys.stderr)
        return 2
    if not args.start_clearance_m >= 0.0:
        print("error: --start-clearance-m must be >= 0", file=sys.stderr)
        return 2
    if args.duration_s is not None:
        scenarios = [s.with_changes(duration_s=args.duration_s) for s in scenarios]
    if args.resume and args.out is None:
        print("error: --resume needs the campaign's --out", file=sys.stderr)
        return 2
    if args.autopilot == "px4":
        from .sim.px4_sitl import find_px4_sitl

        if args.fast:
            print("error: --fast flies its own in-process autopilot, not PX4", file=sys.stderr)
            return 2
        if find_px4_sitl() is None:
            print("error: no PX4 SITL (../shared/px4-sitl, or COMPANION_PX4_SITL)", file=sys.stderr)
            return 2
    out = args.out or Path("sim-results") / f"campaign-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        result = run_campaign(
            scenarios,
            args.runs,
            out,
            args.jobs,
            args.seed,
            unfiltered=not args.no_unfiltered,
            randomisation=Randomisation(min_start_clearance_m=args.start_clearance_m),
            fast=args.fast,
            randomise_draws=args.worlds is None,
            scheduler=args.scheduler,
            resume=args.resume,
            autopilot=args.autopilot,
        )
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_table(result["table"]))
    print(format_throughput(result["throughput"]))
    print(format_worst(result["worst"], out / "campaign.json", result["throughput"]["autopilot"]))
    print(f"wrote {out / 'campaign.json'}")
    # Failure: a run with the filter on that collided or came below eps, or any void run
    # (one that did not fly what it was for), or one that failed to fly at all.
    rows = result["table"]
    broken = sum(r["collisions"] + r.get("below_eps", 0) for r in rows if r["filter"])
    void = sum(r.get("void", 0) + r["failed_to_fly"] for r in rows)
    if void:
        print(f"{void} run(s) void or failed to fly: see their folders", file=sys.stderr)
    return 1 if broken or void else 0


def _actuation_lag(args: argparse.Namespace) -> int:
    from .analysis.actuation_lag import fit_axis, report
    from .flightlog.ulog import RateLoopLogError, read_rate_loop

    try:
        series = read_rate_loop(args.ulog)
        fits = [fit_axis(axis, *arrays) for axis, arrays in series.items()]
    except (OSError, RateLoopLogError, ValueError) as exc:
        print(f"error: {args.ulog}: {exc}", file=sys.stderr)
        return 2
    text, data = report(fits, args.ulog.name)
    print(text)
    if args.json is not None:
        import json

        args.json.write_text(json.dumps(data, indent=2) + "\n")
    return 0 if data["actuation_lag_s"] is not None else 1


def _plot(args: argparse.Namespace) -> int:
    from .analysis.plots import plot_log
    from .flightlog.log import read_log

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


def _teleop(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    from .teleop.ground import run_ground_teleop

    logging.basicConfig(level="INFO", format="%(asctime)s %(levelname)s %(name)s %(message)s")
    with contextlib.suppress(KeyboardInterrupt):
        return asyncio.run(run_ground_teleop(args))
    return 0


def _refuse_host_errors(source, errors: list[str]) -> None:
    """host_checks' errors, raised as the config's own are (one line each, exit 2)."""
    from .config import ConfigError

    if errors:
        where = source or "the default configuration"
        raise ConfigError(f"{where}: invalid on this machine:\n  " + "\n  ".join(errors))


def _run(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    from .config import ConfigError, load_settings
    from .edges.service import ServiceNotifier, use_journal_if_systemd

    logging.basicConfig(
        level=args.log_level.upper(),
        format="%(asctime)s %(levelname)s %(name)s %(message)s",
        stream=sys.stderr,
    )
    use_journal_if_systemd()  # under systemd: native journal entries with EVENT=... fields
    from .host_checks import host_errors

    try:
        params = load_settings(args.config)
        live = _foxglove_live(args.foxglove_live)
        if live is not None:
            from .config import FoxgloveLiveSection

            settings = params.settings.model_copy(
                update={"foxglove_live": FoxgloveLiveSection(**live)}
            )
            params = params.model_copy(update={"settings": settings})
        _refuse_host_errors(args.config, host_errors(params.settings))
    except (ConfigError, ValueError) as exc:
        print(f"error: refusing to start: {exc}", file=sys.stderr)
        first = str(exc).splitlines()[0] if str(exc) else "invalid config"
        ServiceNotifier().status(f"refusing to start: invalid config: {first}")
        return 2  # the unit's RestartPreventExitStatus: a bad file is not retried
    from .app.app import run_app

    return asyncio.run(run_app(params))


def _mock(args: argparse.Namespace) -> int:
    from .sim.mock_px4 import MockConfig, MockPX4
    from .sim.vehicle import VehicleConfig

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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
