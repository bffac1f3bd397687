"""Fixtures: an autopilot (the mocked PX4, or real PX4 SITL) and the real app, on free ports,
always cleaned up.

``autopilot`` is parametrized: each test that takes it runs against the mock and against PX4
SITL with its SIH quadrotor (``companion.sim.px4_sitl``), with the same assertions, judged
on the simulator's truth. One PX4 serves a whole test module (it lands and disarms between
tests); where no PX4 SITL is found, the PX4 half is skipped with one line saying why.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from companion.sim.px4_sitl import Px4Sitl, find_px4_sitl

from .harness import AppProcess, MockPx4Process, free_udp_port, wait_until

NO_PX4 = (
    "no PX4 SITL found (../shared/px4-sitl, or set COMPANION_PX4_SITL; docs/px4.md): "
    "the PX4 half of the flight tests is skipped"
)


@pytest.fixture
def busy_cpus():
    """Two processes spinning on the CPUs for the test's length (a loaded 2-core machine)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    yield procs
    for proc in procs:
        proc.kill()
        proc.wait(5)


@pytest.fixture
def mavlink_port() -> int:
    return free_udp_port()


@pytest.fixture
def mock_px4(tmp_path, mavlink_port):
    mock = MockPx4Process(tmp_path, mavlink_port)
    yield mock
    mock.stop()


class Px4Holder:
    """PX4 SITL for a module's tests: a fresh PX4 for each test.

    Landing and disarming one PX4 between tests took as long as starting another (8-10 s),
    and left its EKF behind: on the ground after a landing its height drifted 0.5-0.9 m in
    a few seconds (ULog), so the next test would take off from a wrong ground."""

    def __init__(self, factory) -> None:
        self.factory = factory
        self.px4: Px4Sitl | None = None
        self.starts = 0

    def get(self, profile: str = "external_odometry") -> Px4Sitl:
        """A fresh PX4: on the simulated LiDAR-inertial odometry (the paper's vehicle, and
        every PX4 flight test's), or on SIH's GPS and magnetometer (``gps``)."""
        if self.px4 is not None:
            self.px4.stop()
        self.starts += 1
        self.px4 = Px4Sitl(self.factory.mktemp(f"px4-{self.starts}"), profile=profile)
        self.px4.wait_started()
        return self.px4

    def close(self) -> None:
        if self.px4 is not None:
            self.px4.stop()


@pytest.fixture(scope="module")
def px4_holder(tmp_path_factory):
    if find_px4_sitl() is None:
        pytest.skip(NO_PX4)
    holder = Px4Holder(tmp_path_factory)
    yield holder
    holder.close()


MOCK_TWIN_SKIP = (
    "proved on PX4 SITL by its [px4] twin, the same assertions on the real autopilot "
    "(COMPANION_FLY_MOCK_TWINS=1 flies both)"
)


def _fly_mock_twins() -> bool:
    """Whether an ``autopilot`` test flies its mock half too. Where PX4 SITL runs, the mock
    half proves what its PX4 twin proves (the app's behaviour, on a stand-in) at the same
    cost again, so it is skipped; without PX4 it is the flight that runs."""
    return find_px4_sitl() is None or os.environ.get("COMPANION_FLY_MOCK_TWINS") == "1"


@pytest.fixture(params=["mock", "px4"])
def autopilot(request, tmp_path):
    """The mock on a free port, or this module's PX4 SITL on the ground and disarmed."""
    if request.param == "mock":
        if getattr(request.node, "has_px4_twin", False) and not _fly_mock_twins():
            pytest.skip(MOCK_TWIN_SKIP)
        mock = MockPx4Process(tmp_path, free_udp_port())
        yield mock
        mock.stop()
    else:
        yield request.getfixturevalue("px4_holder").get()


def pytest_collection_modifyitems(config, items):
    """Every test here flies (``flight``); those that need PX4 SITL are ``px4`` too."""
    here = Path(__file__).resolve().parent
    flown_on: dict[tuple, set] = {}
    for item in items:
        if here not in Path(item.fspath).resolve().parents:
            continue
        item.add_marker(pytest.mark.flight)
        params = getattr(getattr(item, "callspec", None), "params", {})
        if params.get("autopilot") == "px4" or "px4_sitl" in item.name:
            item.add_marker(pytest.mark.px4)
        if "autopilot" in params:
            flown_on.setdefault(_twin_key(item, params), set()).add(params["autopilot"])
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        if params.get("autopilot") == "mock":
            # Only a test also flown on PX4 has a twin; a mock-only one always flies.
            item.has_px4_twin = "px4" in flown_on.get(_twin_key(item, params), set())


def _twin_key(item, params: dict) -> tuple:
    others = tuple(sorted((k, repr(v)) for k, v in params.items() if k != "autopilot"))
    return (str(item.fspath), item.originalname, others)


@pytest.fixture
def start_app(tmp_path, request):
    apps: list[AppProcess] = []

    def start(overrides: dict | None = None, port: int | None = None, autopilot=None) -> AppProcess:
        """The app on ``port`` (or ``autopilot``'s, with what its profile needs: the odometry
        to forward), with ``overrides`` on top."""
        merged: dict = {}
        if autopilot is not None:
            port = autopilot.app_port
            for section, values in getattr(autopilot, "app_overrides", {}).items():
                merged.setdefault(section, {}).update(values)
        for section, values in (overrides or {}).items():
            merged.setdefault(section, {}).update(values)
        if port is None:
            port = request.getfixturevalue("mavlink_port")
        app = AppProcess(tmp_path, port, merged)
        apps.append(app)
        return app

    yield start
    for app in apps:
        app.stop()


def fly(autopilot, start_app, overrides: dict | None = None, log_dir=None):
    """The app in auto engage on ``autopilot``, flying in Offboard at 1.3 m (its flight log
    in ``log_dir``, if given)."""
    base = {"operator": {"allow_fault_injection": True}}
    if log_dir is not None:
        base["flight_log"] = {"directory": str(log_dir), "min_free_mb": 20}
    for section, values in (overrides or {}).items():
        base.setdefault(section, {}).update(values)
    app = start_app(base, autopilot=autopilot)
    try:
        wait_until(lambda: app.status()["state"] == "flying", 90, "the app to fly in Offboard")
        wait_until(lambda: autopilot.status()["mode"] == "OFFBOARD", 5, "PX4 in OFFBOARD")
        wait_until(lambda: not app.status()["climbing"], 20, "the climb to 1.3 m")
    except AssertionError as exc:
        alive = app.proc.poll() is None
        raise AssertionError(
            f"{exc}\napp alive: {alive}\n--- app log ---\n{app.log()[-4000:]}"
            f"\n--- autopilot log ---\n{autopilot.log()[-2000:]}"
        ) from None
    return app


@pytest.fixture
def flying(autopilot, start_app):
    return fly(autopilot, start_app), autopilot
