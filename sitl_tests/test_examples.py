"""The operator-channel example flies the real app on the mocked PX4, judged on the truth."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from .conftest import fly
from .harness import MockPx4Process, free_udp_port

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "operator_client.py"


def test_the_operator_client_flies_the_vehicle_north(tmp_path, start_app):
    mock = MockPx4Process(tmp_path, free_udp_port())
    try:
        app = fly(mock, start_app)
        north_before = mock.status()["position_ned"][0]
        result = subprocess.run(
            [sys.executable, str(EXAMPLE), "--port", str(app.operator_port), "--north", "0.8",
             "--seconds", "4"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        moved = mock.status()["position_ned"][0] - north_before
        assert moved > 1.5, (moved, result.stdout)  # 0.8 m/s for 4 s, after the ramp up
        assert "flying: position_ned" in result.stdout
    finally:
        mock.stop()
