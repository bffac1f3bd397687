"""Options and checks that more than one command shares."""

from __future__ import annotations

import argparse


def add_foxglove_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--foxglove-live",
        metavar="[HOST:]PORT",
        default=None,
        help="serve the flight log's channels live to Foxglove (ws://HOST:PORT; HOST defaults "
        "to 127.0.0.1; subscribe only); the config's foxglove_live section does the same",
    )


def foxglove_live(value: str | None) -> dict | None:
    """``[HOST:]PORT`` as the config's ``foxglove_live`` section (ValueError if malformed)."""
    if value is None:
        return None
    host, _, port = value.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"--foxglove-live {value!r}: expected [HOST:]PORT")
    return {"enabled": True, "host": host.strip("[]") or "127.0.0.1", "port": int(port)}


def add_lidar_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--lidar",
        default=None,
        help="simulated LiDAR BEAMSxCOLUMNS (default the scenario's, an OS0-64 at 1024); "
        "coarser is cheaper: see companion bench sim",
    )


def refuse_host_errors(source, errors: list[str]) -> None:
    """host_checks' errors, raised as the config's own are (one line each, exit 2)."""
    from ..config import ConfigError

    if errors:
        where = source or "the default configuration"
        raise ConfigError(f"{where}: invalid on this machine:\n  " + "\n  ".join(errors))


def no_px4_sitl_error() -> str | None:
    """Why ``--autopilot px4`` cannot fly here, or None."""
    from ..sim.px4_sitl import find_px4_sitl

    if find_px4_sitl() is None:
        return "no PX4 SITL (../shared/px4-sitl, or COMPANION_PX4_SITL)"
    return None


def add_path_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--operator",
        choices=["own", "path"],
        default="own",
        help="own: the scenario's operator; path: a pilot following a planned path that keeps "
        "--clearance-m from every surface, at up to --speed-m-s, to its end (the benchmark "
        "of getting in the way, docs/experiments.md); a campaign flies each named scenario "
        "once with it (a path is planned for its start)",
    )
    parser.add_argument("--clearance-m", type=float, default=1.0, help="the path's clearance")
    parser.add_argument("--speed-m-s", type=float, default=1.5, help="the path's top speed")


def path_of(args: argparse.Namespace) -> tuple[float, float] | None:
    """``(clearance_m, speed_m_s)`` of ``--operator path``, or None (ValueError if invalid)."""
    if args.operator != "path":
        return None
    if not 0.0 < args.clearance_m <= 10.0 or not 0.0 < args.speed_m_s <= 10.0:
        raise ValueError("--clearance-m and --speed-m-s must be in (0, 10]")
    return args.clearance_m, args.speed_m_s
