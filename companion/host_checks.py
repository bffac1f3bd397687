"""What a configuration must agree with on the machine it runs on, checked before it flies.

``config/`` checks a file by itself; these need the host: the flight log's directory must
be one this user can write (a path that is a file, or a read-only directory, made ``run`` die
with a traceback and exit 1, which systemd restarts), and the app's own stall watchdog must
fire before systemd's (``loop.stall_timeout_s`` below the unit's ``WatchdogSec``, or systemd
kills the app before it has commanded Hold). ``companion check-config`` and ``companion run``
both call :func:`host_errors`; either refuses with exit 2 and the key named (issue 13,
item 9).

The watchdog is read from ``WATCHDOG_USEC`` when systemd started this process, else from the
installed unit (``/etc/systemd/system/companion.service``), else from the unit this package
ships.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path

from .config import Settings

SHIPPED_UNIT = Path(__file__).resolve().parent.parent / "systemd" / "companion.service"
INSTALLED_UNIT = Path("/etc/systemd/system/companion.service")

_DURATION = re.compile(r"^\s*WatchdogSec\s*=\s*([0-9.]+)\s*(ms|s|min)?\s*$", re.MULTILINE)
_UNIT_S = {"ms": 1e-3, "s": 1.0, "min": 60.0, None: 1.0}


def host_errors(
    settings: Settings,
    env: Mapping[str, str] | None = None,
    units: tuple[Path, ...] = (INSTALLED_UNIT, SHIPPED_UNIT),
) -> list[str]:
    env = os.environ if env is None else env
    errors = []
    why = flight_log_directory_problem(settings.flight_log.directory)
    if why is not None:
        errors.append(f"flight_log.directory = {settings.flight_log.directory!r}: {why}")
    watchdog = watchdog_s(env, units)
    if watchdog is not None and settings.loop.stall_timeout_s >= watchdog[0]:
        errors.append(
            f"loop.stall_timeout_s = {settings.loop.stall_timeout_s!r}: must be below the "
            f"service's WatchdogSec ({watchdog[0]:g} s, from {watchdog[1]}), or systemd kills "
            "the app before its own watchdog has commanded Hold"
        )
    return errors


def flight_log_directory_problem(directory: str) -> str | None:
    """Why the flight log could not be written there ("" is no log), or None."""
    if not directory:
        return None
    path = Path(directory)
    if path.exists() and not path.is_dir():
        return "exists and is not a directory"
    existing = path
    while not existing.exists():  # the log makes the missing directories
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is not a directory"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable by this user (uid {os.getuid()})"
    return None


def watchdog_s(env: Mapping[str, str], units: tuple[Path, ...]) -> tuple[float, str] | None:
    """systemd's watchdog period and where it was read, or None when there is none."""
    usec = env.get("WATCHDOG_USEC")
    if usec and usec.isdigit():
        return int(usec) / 1e6, "WATCHDOG_USEC"
    for unit in units:
        try:
            text = unit.read_text()
        except OSError:
            continue
        match = _DURATION.search(text)
        if match is not None:
            return float(match.group(1)) * _UNIT_S[match.group(2)], str(unit)
    return None
