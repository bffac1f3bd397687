"""systemd's side of the app: the notify protocol (READY, STATUS, WATCHDOG, STOPPING) and
structured journal logging. Both do nothing unless systemd started the process.

The watchdog is fed from the control loop itself: a tick that finishes pings (at most every
quarter of ``WatchdogSec``), so a hung loop stops the pings and systemd kills and restarts
the service. Before the loop runs (waiting for PX4), a task of the event loop pings instead.
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections.abc import Callable, Mapping

log = logging.getLogger("companion.service")

_FIELD = re.compile(r"(\w+)=('[^']*'|\"[^\"]*\"|\S+)")


def _send_with_libsystemd(line: str) -> None:
    from cysystemd.daemon import Notification, notify

    name, _, value = line.partition("=")
    kind = Notification[name]
    error = notify(kind, None if kind.value.constant is not None else value)
    if isinstance(error, Exception):
        raise error


class ServiceNotifier:
    """``sd_notify`` for the app. ``send`` is injectable for tests that do not want
    libsystemd; the default goes through it (cysystemd), to ``$NOTIFY_SOCKET``."""

    def __init__(
        self,
        env: Mapping[str, str] | None = None,
        send: Callable[[str], None] | None = None,
    ) -> None:
        env = os.environ if env is None else env
        self.enabled = bool(env.get("NOTIFY_SOCKET"))
        self._send = send or _send_with_libsystemd
        self.watchdog_interval_s: float | None = None
        usec, pid = env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")
        if self.enabled and usec and (pid is None or pid == str(os.getpid())):
            self.watchdog_interval_s = int(usec) / 1e6 / 4
        self.ready_sent = False
        self._status: str | None = None
        self._last_ping = -math.inf
        self._failed = False

    def _notify(self, line: str) -> None:
        if not self.enabled:
            return
        try:
            self._send(line)
        except Exception as exc:  # systemd gone: say it once, never stop flying for it
            if not self._failed:
                self._failed = True
                log.error("event=notify_failed line=%r error=%s", line.split("=")[0], exc)

    def ready(self) -> None:
        if not self.ready_sent:
            self.ready_sent = True
            self._notify("READY=1")
            log.info("event=service_ready")

    def status(self, text: str) -> None:
        """``STATUS=`` for ``systemctl status``; sent only when it changes."""
        if text != self._status:
            self._status = text
            self._notify(f"STATUS={text}")

    def watchdog(self, now_s: float) -> None:
        if self.watchdog_interval_s is None or now_s - self._last_ping < self.watchdog_interval_s:
            return
        self._last_ping = now_s
        self._notify("WATCHDOG=1")

    def stopping(self, why: str) -> None:
        self.status(f"stopping: {why}")
        self._notify("STOPPING=1")


def journal_fields(message: str) -> dict[str, str]:
    """The ``key=value`` pairs of an ``event=...`` log line, as journal fields
    (``EVENT=state``, ``REASON=...``), so that ``journalctl EVENT=fault`` finds them."""
    fields = {}
    for key, value in _FIELD.findall(message):
        fields[key.upper()] = value.strip("'\"")
    return fields if "EVENT" in fields else {}


class _EventFields(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        for key, value in journal_fields(record.getMessage()).items():
            if not hasattr(record, key):
                setattr(record, key, value)
        return True


def use_journal_if_systemd(env: Mapping[str, str] | None = None) -> bool:
    """Under systemd (``$JOURNAL_STREAM`` set), log to the journal natively with each event's
    fields; elsewhere keep the console handler. Returns whether the journal is used."""
    env = os.environ if env is None else env
    if not env.get("JOURNAL_STREAM"):
        return False
    try:
        from cysystemd.journal import JournaldLogHandler
    except ImportError:  # pragma: no cover - a dependency; stderr still reaches the journal
        return False
    handler = JournaldLogHandler(identifier="companion")
    handler.addFilter(_EventFields())
    root = logging.getLogger()
    root.handlers = [handler]
    return True
