"""The console script, run as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from companion.config import DEFAULT_CONFIG_PATH


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_check_config_accepts_the_default_file():
    result = run("check-config", str(DEFAULT_CONFIG_PATH))
    assert result.returncode == 0, result.stderr
    assert "valid" in result.stdout


def test_check_config_explains_a_bad_file(tmp_path: Path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("cbf:\n  p0: 3.0\n  kapa: 1.0\n")
    result = run("check-config", str(bad))
    assert result.returncode == 2
    assert "cbf.kapa" in result.stderr


def test_bench_cbf_prints_a_table_and_writes_json(tmp_path: Path):
    out = tmp_path / "cbf.json"
    result = run("bench", "cbf", "--quick", "--no-torch", "--sizes", "10,400", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert "median / p99" in result.stdout
    data = json.loads(out.read_text())
    assert [row["n"] for row in data["rows"]] == [10, 400]
    for row in data["rows"]:
        assert row["composition"]["median_us"] > 0.0
        assert row["qp_on_status"] == "solved"
        assert row["qp_off_status"] == "inactive"
