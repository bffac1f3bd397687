"""Processes of a simulated flight: the real app and the mocked PX4, over real UDP.

Used by the SITL tests and the loop benchmark. Every port is picked free (never 14540), and
every process started here is stopped by its owner (``stop``).
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent.parent


# Ports handed to the processes a run starts come from below Linux's ephemeral range
# (32768-60999): a port the kernel picked (bind to 0) is free when picked but may be taken,
# before our process binds it, as the local port of any outgoing connection on the machine
# (a Zenoh peer connecting, seen: "Address already in use"). Here only another picker can.
PICK_RANGE = (20000, 32000)


def _free_port(kind: int) -> int:
    rng = random.SystemRandom()
    for _ in range(200):
        port = rng.randrange(*PICK_RANGE)
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    raise RuntimeError(f"no free port in {PICK_RANGE} after 200 tries")


def free_udp_port() -> int:
    return _free_port(socket.SOCK_DGRAM)


def udp_request(port: int, request: dict, timeout_s: float = 1.0) -> dict:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(timeout_s)
        s.sendto(json.dumps(request).encode(), ("127.0.0.1", port))
        data, _ = s.recvfrom(1 << 22)
    return json.loads(data)


def wait_until(predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    last_error: Exception | None = None
    while time.monotonic() < end:
        try:
            if predicate():
                return
        except (OSError, ValueError) as exc:  # a process still starting up
            last_error = exc
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what} ({last_error})")


class Process:
    def __init__(self, args: list[str], log_path: Path, env: dict | None = None) -> None:
        self.log_path = log_path
        self._log = log_path.open("w")
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "companion.cli", *args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
            env=env,
        )

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout=timeout_s)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._log.close()


# Below the kernel's threaded interrupts (50), the app above its autopilot's stand-in, as in
# companion bench loop.
APP_RT_PRIORITY = 20
MOCK_RT_PRIORITY = 19


def _may_realtime() -> bool:
    """Root, or CAP_SYS_NICE in the effective set: SCHED_FIFO will be granted."""
    if os.geteuid() == 0:
        return True
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return bool(int(line.split()[1], 16) & (1 << 23))  # CAP_SYS_NICE
    except (OSError, ValueError):
        pass
    return False


class SimOdometryProcess(Process):
    """The simulated LiDAR-inertial odometry (``companion sim-odometry``) of a simulator whose
    truth answers on ``truth_control_port``: it listens for Zenoh on a free TCP port, where
    the app connects (``app_overrides``), and takes drills on a control socket."""

    def __init__(self, tmp: Path, truth_control_port: int, *extra: str) -> None:
        self.zenoh_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        self.control_port = free_udp_port()
        super().__init__(
            ["sim-odometry", "--truth-control-port", str(truth_control_port),
             "--listen", self.zenoh_endpoint, "--control-port", str(self.control_port), *extra],
            tmp / "odometry.log",
        )  # fmt: skip
        wait_until(lambda: self.request({"cmd": "status"})["ok"], 15, "the odometry to start")

    def request(self, request: dict) -> dict:
        return udp_request(self.control_port, request)

    def app_overrides(self) -> dict:
        return {"external_odometry": {"enabled": True, "connect": [self.zenoh_endpoint]}}


class MockPx4Process(Process):
    # How far its odometry may be from its truth (the tests' allowance on truth judgements):
    # the mock's estimator is exact but for the noise it is asked to add.
    estimator_error_m = 0.05
    estimator_height_error_m = 0.05
    obstacle_speed_margin_m_s = 0.0  # the mock's estimate is its truth
    estimator_velocity_error_m_s = 0.05

    def __init__(
        self, tmp: Path, mavlink_port: int, *extra: str, external_odometry: bool = False
    ) -> None:
        """``external_odometry``: the mock's EKF follows a simulated LiDAR-inertial odometry
        that the app forwards (sim/vision_estimator.py), started here beside it."""
        self.app_port = mavlink_port
        self.control_port = free_udp_port()
        self.odometry: SimOdometryProcess | None = None
        if external_odometry:
            extra = (*extra, "--estimator", "external")
        super().__init__(
            [
                "mock-px4",
                "--mavlink-port",
                str(mavlink_port),
                "--control-port",
                str(self.control_port),
                # PX4 has a processor and an RTOS of its own: on shared cores its stand-in
                # must not be starved by what else runs (unprivileged: normal scheduling)
                *(["--realtime-priority", str(MOCK_RT_PRIORITY)] if _may_realtime() else []),
                *extra,
            ],
            tmp / "mock.log",
        )
        wait_until(lambda: self.request({"cmd": "status"})["ok"], 15, "the mock PX4 to start")
        if external_odometry:
            self.odometry = SimOdometryProcess(tmp, self.control_port)

    @property
    def app_overrides(self) -> dict:
        """What the app's config needs for this autopilot (the odometry to forward)."""
        return {} if self.odometry is None else self.odometry.app_overrides()

    def request(self, request: dict) -> dict:
        return udp_request(self.control_port, request)

    def status(self) -> dict:
        return self.request({"cmd": "status"})

    def stop(self) -> None:
        if self.odometry is not None:
            self.odometry.stop()
        super().stop()

    def fault(self, name: str, on: bool = True) -> None:
        if name == "kill":  # the autopilot dies
            self.proc.kill()
            self.proc.wait(5)
            return
        assert self.request({"cmd": "fault", "name": name, "on": on})["ok"]


class AppProcess(Process):
    def __init__(
        self,
        tmp: Path,
        mavlink_port: int,
        overrides: dict | None = None,
        env: dict | None = None,
    ) -> None:
        """The app with ``engage: auto`` on ``udpin://127.0.0.1:mavlink_port``; ``overrides``
        are merged into the generated config, section by section; ``env`` is added to the
        environment (``NOTIFY_SOCKET``, say)."""
        self.operator_port = free_udp_port()
        config = {
            "px4": {
                "connection_url": f"udpin://127.0.0.1:{mavlink_port}",
                "engage": "auto",
                "simulation": True,
                "takeoff_altitude_m": 1.3,
            },
            "operator": {"port": self.operator_port},
            # As on the vehicle (config/orin.yaml): the loop under SCHED_FIFO, so that a
            # busy machine (a campaign beside the tests) delays it less than 5 ticks in a
            # row; where that is not allowed the app logs realtime_unavailable and goes on.
            "loop": {"realtime_priority": APP_RT_PRIORITY},
        }
        for section, values in (overrides or {}).items():
            config.setdefault(section, {}).update(values)
        self.config_path = tmp / "app.yaml"
        self.config_path.write_text(yaml.safe_dump(config))
        super().__init__(["run", "--config", str(self.config_path)], tmp / "app.log", env)

    def request(self, request: dict) -> dict:
        return udp_request(self.operator_port, request)

    def status(self) -> dict:
        return self.request({"cmd": "status"})

    def velocity(self, ned: list[float]) -> None:
        assert self.request({"cmd": "velocity", "ned": ned})["ok"]


class SimLidarProcess(Process):
    def __init__(
        self,
        tmp: Path,
        scene: dict,
        mock_control_port: int,
        connect: str,
        zenoh_config: str = "",
        key: str = "ouster/points",
    ) -> None:
        tmp.mkdir(parents=True, exist_ok=True)
        scene_path = tmp / "scene.yaml"
        scene_path.write_text(yaml.safe_dump(scene))
        super().__init__(
            [
                "sim-lidar",
                "--scene",
                str(scene_path),
                "--mock-control-port",
                str(mock_control_port),
                "--connect",
                connect,
                "--zenoh-config",
                zenoh_config,
                "--key",
                key,
            ],
            tmp / "lidar.log",
        )


def free_tcp_port() -> int:
    return _free_port(socket.SOCK_STREAM)
