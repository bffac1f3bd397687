"""``companion make-certs DIR``: a CA and certificates for the Zenoh links (mutual TLS, the
names the access control matches). Never replaces an existing CA."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "make-certs"
HELP = "a CA and certificates for the Zenoh links (mutual TLS, ACL names)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("directory", type=Path, help="e.g. /etc/companion/tls")
    parser.add_argument(
        "--vehicle-host",
        nargs="+",
        default=["localhost", "127.0.0.1"],
        help="the names/addresses the ground station connects to the vehicle by",
    )
    parser.add_argument("--days", type=int, default=825)


def run(args: argparse.Namespace) -> int:
    from ..security.certs import make_certificates

    if (args.directory / "ca.key").exists():
        print(
            f"error: {args.directory} already holds a CA; refusing to replace it", file=sys.stderr
        )
        return 2
    for path in make_certificates(args.directory, args.vehicle_host, args.days):
        print(f"wrote {path}")
    return 0
