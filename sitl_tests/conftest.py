"""Fixtures: a mocked PX4 and the real app, on free ports, always cleaned up."""

from __future__ import annotations

import pytest

from .harness import AppProcess, MockPx4Process, free_udp_port, wait_until


@pytest.fixture
def mavlink_port() -> int:
    return free_udp_port()


@pytest.fixture
def mock_px4(tmp_path, mavlink_port):
    mock = MockPx4Process(tmp_path, mavlink_port)
    yield mock
    mock.stop()


@pytest.fixture
def start_app(tmp_path, mavlink_port):
    apps: list[AppProcess] = []

    def start(overrides: dict | None = None) -> AppProcess:
        app = AppProcess(tmp_path, mavlink_port, overrides)
        apps.append(app)
        return app

    yield start
    for app in apps:
        app.stop()


@pytest.fixture
def flying(mock_px4, start_app):
    """The app in auto engage, flying in Offboard at 1.3 m."""
    app = start_app({"operator": {"allow_fault_injection": True}})
    try:
        wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly in Offboard")
        wait_until(lambda: mock_px4.status()["mode"] == "OFFBOARD", 5, "PX4 in OFFBOARD")
    except AssertionError as exc:
        # Seen once in a full CI run and never alone: keep what is needed to find out why.
        alive = app.proc.poll() is None
        raise AssertionError(
            f"{exc}\napp alive: {alive}\n--- app log ---\n{app.log()[-4000:]}"
            f"\n--- mock log ---\n{mock_px4.log()[-2000:]}"
        ) from None
    return app, mock_px4
