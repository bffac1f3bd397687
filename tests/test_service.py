"""The systemd edge: the notify lines it sends, when; and the journal's event fields."""

from __future__ import annotations

import logging
import os

from companion.edges.service import ServiceNotifier, journal_fields


def _notifier(env: dict) -> tuple[ServiceNotifier, list[str]]:
    sent: list[str] = []
    return ServiceNotifier(env, sent.append), sent


def test_nothing_is_sent_unless_systemd_started_us() -> None:
    n, sent = _notifier({})
    n.ready()
    n.status("x")
    n.watchdog(100.0)
    n.stopping("y")
    assert sent == []


def test_ready_once_status_on_change_watchdog_at_a_quarter_of_its_period() -> None:
    n, sent = _notifier({"NOTIFY_SOCKET": "/run/x", "WATCHDOG_USEC": "2000000"})
    assert n.watchdog_interval_s == 0.5
    n.ready()
    n.ready()
    n.status("waiting for PX4")
    n.status("waiting for PX4")
    n.status("flying")
    for t in (0.0, 0.1, 0.49, 0.5, 0.9, 1.01):
        n.watchdog(t)
    n.stopping("asked to stop")
    assert sent == [
        "READY=1",
        "STATUS=waiting for PX4",
        "STATUS=flying",
        "WATCHDOG=1",
        "WATCHDOG=1",
        "WATCHDOG=1",
        "STATUS=stopping: asked to stop",
        "STOPPING=1",
    ]


def test_the_watchdog_of_another_process_is_not_ours() -> None:
    n, _ = _notifier({"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"})
    assert n.watchdog_interval_s is None
    own = {"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": str(os.getpid())}
    assert _notifier(own)[0].watchdog_interval_s == 0.25


def test_a_dead_notify_socket_is_logged_once_and_never_raises(caplog) -> None:
    def broken(line: str) -> None:
        raise ConnectionRefusedError("no systemd")

    n = ServiceNotifier({"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "1000"}, broken)
    with caplog.at_level(logging.ERROR):
        for t in range(5):
            n.watchdog(float(t))
    assert caplog.text.count("event=notify_failed") == 1


def test_event_lines_become_journal_fields() -> None:
    line = "event=state old=flying new=holding reason='control loop stalled (watchdog)'"
    assert journal_fields(line) == {
        "EVENT": "state",
        "OLD": "flying",
        "NEW": "holding",
        "REASON": "control loop stalled (watchdog)",
    }
    assert journal_fields("no fields here") == {}
    assert journal_fields("a=1 b=2") == {}  # only event lines are structured


def test_under_systemd_the_log_goes_to_the_journal_with_event_fields() -> None:
    from cysystemd.journal import JournaldLogHandler

    from companion.edges.service import use_journal_if_systemd

    root = logging.getLogger()
    saved = root.handlers[:]
    try:
        assert use_journal_if_systemd({}) is False
        assert root.handlers == saved  # not under systemd: the console stays
        assert use_journal_if_systemd({"JOURNAL_STREAM": "8:1234"}) is True
        [handler] = root.handlers
        assert isinstance(handler, JournaldLogHandler)
        record = logging.LogRecord(
            "companion.app", logging.ERROR, __file__, 1,
            "event=fault reason=%r state=%s", ("odometry stale", "flying"), None,
        )  # fmt: skip
        assert all(f.filter(record) for f in handler.filters)
        assert (record.EVENT, record.REASON, record.STATE) == ("fault", "odometry stale", "flying")
    finally:
        root.handlers = saved
