"""scripts/install-vehicle.sh laid out in a scratch root (no useradd, no systemctl)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _install(tmp_path: Path) -> subprocess.CompletedProcess:
    """The script into a scratch root; this checkout's environment stands in for the venv
    it would create."""
    prefix = tmp_path / "opt"
    (prefix / ".venv" / "bin").mkdir(parents=True, exist_ok=True)
    companion = prefix / ".venv" / "bin" / "companion"
    if not companion.exists():
        companion.symlink_to(Path(sys.executable).parent / "companion")
    env = {**os.environ, "PREFIX": str(prefix), "ETC_DIR": str(tmp_path / "etc"),
           "UNIT_DIR": str(tmp_path / "units"), "NO_SYSTEM": "1"}  # fmt: skip
    return subprocess.run(
        ["bash", "scripts/install-vehicle.sh"], cwd=ROOT, env=env, capture_output=True,
        text=True, timeout=120,
    )  # fmt: skip


def test_it_lays_out_the_service_and_never_overwrites_a_config(tmp_path: Path) -> None:
    prefix = tmp_path / "opt"
    result = _install(tmp_path)
    assert result.returncode == 0, result.stderr
    etc = tmp_path / "etc"
    assert "installed; start it with: systemctl start companion" in result.stdout  # checked
    shipped = (ROOT / "config" / "orin.yaml").read_text()
    assert (etc / "orin.yaml").read_text() == shipped.replace("/etc/companion", str(etc))
    assert sorted(p.name for p in (etc / "zenoh").iterdir()) == [
        "vehicle-perception.json5",
        "vehicle-teleop.json5",
    ]
    assert (etc.stat().st_mode & 0o777) == 0o750
    unit = (tmp_path / "units" / "companion.service").read_text()
    assert f"ExecStart={prefix}/.venv/bin/companion run --config {etc}/orin.yaml" in unit
    edited = "px4: {connection_url: 'serial:///dev/ttyTHS1:921600', engage: auto}\n"
    (etc / "orin.yaml").write_text(edited)
    again = _install(tmp_path)
    assert again.returncode == 0, again.stderr
    assert (etc / "orin.yaml").read_text() == edited
    # and it is checked: auto engage on a vehicle link is refused, and the install says so
    assert "px4.engage = auto" in again.stderr
    assert "fix" in again.stderr


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_the_installed_unit_verifies(tmp_path: Path) -> None:
    assert _install(tmp_path).returncode == 0
    result = subprocess.run(
        ["systemd-analyze", "verify", str(tmp_path / "units" / "companion.service")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
