"""systemd/companion.service: what it must say, verified by systemd itself where installed."""

from __future__ import annotations

import configparser
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parent.parent / "systemd" / "companion.service"
needs_systemd = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed"
)


def _service() -> configparser.SectionProxy:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # keys are case-sensitive
    parser.read_string(UNIT.read_text())
    return parser["Service"]


def test_the_unit_is_notify_watchdog_restart_on_failure_as_its_own_user() -> None:
    s = _service()
    assert s["Type"] == "notify"
    assert s["NotifyAccess"] == "main"
    assert s["WatchdogSec"] == "2s"
    assert s["Restart"] == "on-failure"
    assert s["RestartPreventExitStatus"] == "2"  # an invalid config is not retried
    assert (s["User"], s["Group"]) == ("companion", "companion")
    assert set(s["SupplementaryGroups"].split()) == {"dialout", "input"}
    assert s["StateDirectory"] == "companion"
    assert s["LogsDirectory"] == "companion"
    for key in ("NoNewPrivileges", "ProtectHome", "PrivateTmp", "ProtectKernelTunables",
                "ProtectKernelModules", "ProtectControlGroups", "RestrictNamespaces"):  # fmt: skip
        assert s[key] == "yes", key
    assert s["ProtectSystem"] == "strict"
    assert s["CapabilityBoundingSet"] == "CAP_SYS_NICE"
    unit_text = UNIT.read_text()
    assert "StartLimitBurst=" in unit_text
    assert "StartLimitIntervalSec=" in unit_text


def _installed_copy(tmp_path: Path) -> Path:
    """The unit with ExecStart at this checkout's venv, which verify requires to exist."""
    companion = Path(sys.executable).parent / "companion"
    text = UNIT.read_text().replace("/opt/companion/.venv/bin/companion", str(companion))
    path = tmp_path / "companion.service"
    path.write_text(text)
    return path


@needs_systemd
def test_systemd_analyze_verify_accepts_it(tmp_path: Path) -> None:
    result = subprocess.run(
        ["systemd-analyze", "verify", str(_installed_copy(tmp_path))],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    ours = [line for line in result.stderr.splitlines() if "companion.service" in line]
    assert result.returncode == 0, result.stderr
    assert ours == [], ours


@needs_systemd
def test_its_exposure_is_low(tmp_path: Path) -> None:
    result = subprocess.run(
        ["systemd-analyze", "security", "--offline=true", str(_installed_copy(tmp_path))],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    found = re.search(r"Overall exposure level for companion.service: ([\d.]+)", result.stdout)
    assert found, result.stdout + result.stderr
    # 2.1 when written (systemd 252); what remains is what the job needs: the network,
    # SCHED_FIFO, the serial port and the joystick (the unit's comments say why each).
    assert float(found.group(1)) <= 2.5
