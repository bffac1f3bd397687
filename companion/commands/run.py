"""``companion run``: the safety filter against PX4, the service systemd starts.

An invalid configuration exits 2, which the unit's ``RestartPreventExitStatus`` does not
retry; everything else is the app's own exit code."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .options import add_foxglove_argument

NAME = "run"
HELP = "run the safety filter against PX4 (the service)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None, help="YAML configuration file")
    parser.add_argument("--log-level", default="INFO")
    add_foxglove_argument(parser)


def run(args: argparse.Namespace) -> int:
    import asyncio
    import logging

    from ..config import ConfigError, FoxgloveLiveSection, load_settings
    from ..edges.service import ServiceNotifier, use_journal_if_systemd
    from ..host_checks import host_errors
    from .options import foxglove_live, refuse_host_errors

    logging.basicConfig(
        level=args.log_level.upper(),
        format="%(asctime)s %(levelname)s %(name)s %(message)s",
        stream=sys.stderr,
    )
    use_journal_if_systemd()  # under systemd: native journal entries with EVENT=... fields
    try:
        params = load_settings(args.config)
        live = foxglove_live(args.foxglove_live)
        if live is not None:
            settings = params.settings.model_copy(
                update={"foxglove_live": FoxgloveLiveSection(**live)}
            )
            params = params.model_copy(update={"settings": settings})
        refuse_host_errors(args.config, host_errors(params.settings))
    except (ConfigError, ValueError) as exc:
        print(f"error: refusing to start: {exc}", file=sys.stderr)
        first = str(exc).splitlines()[0] if str(exc) else "invalid config"
        ServiceNotifier().status(f"refusing to start: invalid config: {first}")
        return 2  # the unit's RestartPreventExitStatus: a bad file is not retried
    from ..app.app import run_app

    return asyncio.run(run_app(params))
