"""What a configuration must agree with on its machine (issue 13, item 9)."""

from __future__ import annotations

import os
from pathlib import Path

from companion.config import parse_settings
from companion.host_checks import flight_log_directory_problem, host_errors, watchdog_s


def test_systemds_watchdog_is_read_from_the_environment_first_then_the_unit(tmp_path: Path):
    unit = tmp_path / "companion.service"
    unit.write_text("[Service]\nWatchdogSec=500ms\n")
    assert watchdog_s({"WATCHDOG_USEC": "3000000"}, (unit,)) == (3.0, "WATCHDOG_USEC")
    assert watchdog_s({}, (tmp_path / "missing.service", unit)) == (0.5, str(unit))
    assert watchdog_s({}, (tmp_path / "missing.service",)) is None
    settings = parse_settings({}).settings  # stall_timeout_s 0.25
    assert host_errors(settings, {}, (unit,)) == []
    unit.write_text("[Service]\nWatchdogSec=0.2\n")
    (error,) = host_errors(settings, {}, (unit,))
    assert error.startswith("loop.stall_timeout_s = 0.25: must be below the service's")


def test_a_log_directory_must_be_one_this_user_can_write(tmp_path: Path):
    assert flight_log_directory_problem("") is None
    assert flight_log_directory_problem(str(tmp_path / "new" / "flights")) is None
    a_file = tmp_path / "file"
    a_file.write_text("")
    assert flight_log_directory_problem(str(a_file)) == "exists and is not a directory"
    assert "is not a directory" in flight_log_directory_problem(str(a_file / "flights"))


def test_a_log_directory_this_user_cannot_write_is_refused(tmp_path: Path, monkeypatch):
    """(As root every directory is writable: the access check is what is stood in for.)"""
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    why = flight_log_directory_problem(str(tmp_path / "flights"))
    assert why == f"{tmp_path} is not writable by this user (uid {os.getuid()})"
