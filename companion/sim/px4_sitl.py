"""Real PX4 SITL (PX4's SIH quadrotor) as a target for the flight tests, the benchmark and
``companion sim --autopilot px4``: started, isolated, watched and stopped from here.

Which PX4: ``COMPANION_PX4_SITL`` names a folder holding ``run-sih.sh`` and ``bin/px4-client``
(a prebuilt copy, or a PX4 build laid out the same way, see docs/px4.md); otherwise the
project's sibling ``../shared/px4-sitl`` is used when it exists.

Isolation: each PX4 gets an instance number of its own (1-9: PX4 sends to one fixed port
above 9), chosen so that every UDP port that instance binds or sends to is free, and held by
an exclusive lock file for as long as it runs, so two test modules or two users never share
one. Instance 0 (PX4's default ports, 14540 among them) is never used.

The simulator's truth: SIH sends HIL_STATE_QUATERNION on its display link (``19410 + i``);
it is read here, turned into local NED metres relative to where the vehicle stood at start,
and served by :meth:`Px4Sitl.status` in the same shape as the mock's ``status``, together
with the mode and arming state of PX4's own HEARTBEAT on that link.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from .mock_px4 import MODE_NAMES
from .px4_profiles import (
    EXTERNAL_ODOMETRY_PARAMS,
    PROFILES,
    SIH_IMU_TUNING,
    SIH_SENSORS_OFF,
    read_params_file,
)  # fmt: skip

ROOT = Path(__file__).resolve().parent.parent.parent
TRUTH_RATE_HZ = 50.0
EARTH_RADIUS_M = 6_378_137.0


def find_px4_sitl() -> Path | None:
    """The PX4 SITL folder to use, or None (the caller skips, saying why)."""
    named = os.environ.get("COMPANION_PX4_SITL")
    candidates = [Path(named)] if named else [ROOT.parent / "shared" / "px4-sitl"]
    for folder in candidates:
        if (folder / "run-sih.sh").is_file() and (folder / "bin" / "px4-client").is_file():
            return folder.resolve()
    return None


def instance_ports(i: int) -> list[int]:
    """Every UDP port PX4 instance ``i`` binds or sends to (its px4-rc.mavlink)."""
    return [14540 + i, 14580 + i, 14280 + i, 14030 + i, 13030 + i, 13280 + i, 18570 + i,
            19450 + i, 19410 + i]  # fmt: skip


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def _claim_instance() -> tuple[int, object]:
    lock_dir = Path(tempfile.gettempdir())
    for i in range(1, 10):
        lock = (lock_dir / f"companion-px4-sitl-{i}.lock").open("w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        busy_socket = (lock_dir / f"px4-sock-{i}").exists() and _px4_alive(i)
        if not busy_socket and all(_port_free(p) for p in instance_ports(i)):
            return i, lock
        lock.close()
    raise RuntimeError("no free PX4 SITL instance (1-9): every one has a port or lock taken")


def _px4_alive(i: int) -> bool:
    """A stale px4-sock-i from a killed PX4 is harmless; a live one is another PX4."""
    with contextlib.suppress(OSError), socket.socket(socket.AF_UNIX) as s:
        s.connect(str(Path(tempfile.gettempdir()) / f"px4-sock-{i}"))
        return True
    return False


class GroundStation:
    """What QGroundControl would hear on PX4's GCS link (PX4 listens on 18570 + i): this
    socket, on a free port, sends a GCS HEARTBEAT each second (PX4 then sends to it, as to
    the first peer it hears) and keeps every STATUSTEXT, with its sender's ids."""

    def __init__(self, px4_gcs_port: int) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{px4_gcs_port}", source_system=255, source_component=190,
            dialect="common",
        )  # fmt: skip
        self.texts: list[dict] = []
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="px4-gcs", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last_heartbeat = 0.0
        while not self._stop:
            now = time.monotonic()
            if now - last_heartbeat >= 1.0:
                last_heartbeat = now
                with contextlib.suppress(OSError):
                    self.conn.mav.heartbeat_send(
                        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                        0, 0, 0,
                    )  # fmt: skip
            msg = self.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if msg is not None:
                self.texts.append({
                    "severity": int(msg.severity), "text": str(msg.text).rstrip("\x00"),
                    "source": [msg.get_srcSystem(), msg.get_srcComponent()],
                })  # fmt: skip

    def close(self) -> None:
        self._stop = True
        self._thread.join(1.0)
        self.conn.close()


class Truth:
    """SIH's true state from HIL_STATE_QUATERNION, and PX4's mode from its HEARTBEAT."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
        self._origin: tuple[float, float, float] | None = None
        self.t_s = 0.0  # PX4's clock (the one its ODOMETRY is stamped with)
        self._px4_clock_offset_s = 0.0
        self.position_ned = [math.nan] * 3
        self.velocity_ned = [math.nan] * 3
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.mode = "UNKNOWN"
        self.armed = False
        self.samples = 0
        self.history: deque[tuple[float, list[float], list[float]]] = deque(maxlen=100_000)
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="px4-truth", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "HIL_STATE_QUATERNION":
                self._on_state(msg)
            elif kind == "HIL_ACTUATOR_CONTROLS" and msg.time_usec > 0:
                # PX4 leaves HIL_STATE_QUATERNION's time_usec 0: its clock (the one ODOMETRY
                # is stamped with) comes from the actuator controls beside it, at 200 Hz.
                self._px4_clock_offset_s = msg.time_usec * 1e-6 - time.monotonic()
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
                name = MODE_NAMES.get((main, sub)) or MODE_NAMES.get((main, 0))
                self.mode = name or f"{main}.{sub}"
                self.armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def _on_state(self, msg: object) -> None:
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        if self._origin is None:
            self._origin = (lat, lon, alt)
        lat0, lon0, alt0 = self._origin
        north = math.radians(lat - lat0) * EARTH_RADIUS_M
        east = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        self.position_ned = [north, east, -(alt - alt0)]
        self.velocity_ned = [msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01]
        self.t_s = time.monotonic() + self._px4_clock_offset_s
        self.q = list(msg.attitude_quaternion)
        self.samples += 1
        self.history.append((time.monotonic(), self.position_ned, self.velocity_ned))

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=1.0)
        self.conn.close()


class Px4Sitl:
    """One PX4 SITL with SIH, on an instance of its own, with its truth and its shell.

    ``profile``: ``external_odometry`` (the default, as the paper's vehicle flies) starts PX4
    with config/px4/external_odometry.params and SIH's GPS and magnetometer off, and beside
    it the simulated LiDAR-inertial odometry (``companion sim-odometry``) that the app
    forwards (``app_overrides``); ``gps`` is SIH's GPS and magnetometer, the outdoor profile.
    """

    LOG_TOPICS = (
        "vehicle_local_position_groundtruth", "vehicle_local_position", "vehicle_odometry",
        "vehicle_status", "vehicle_rates_setpoint", "vehicle_thrust_setpoint",
        "vehicle_angular_velocity",
    )  # fmt: skip

    def __init__(
        self,
        work_dir: Path,
        sitl: Path | None = None,
        params: dict | None = None,
        extra_log_topics: tuple[str, ...] = (),
        start_params: dict | None = None,
        profile: str = "external_odometry",
    ):
        """``params`` are set at the end of PX4's startup (``extras.txt``); ``start_params``
        before any module starts (``PX4_PARAM_<NAME>``: what EKF2 and the sensors read once)."""
        self.sitl = sitl or find_px4_sitl()
        if self.sitl is None:
            raise FileNotFoundError("no PX4 SITL: set COMPANION_PX4_SITL (see docs/px4.md)")
        if profile not in ("external_odometry", "gps"):
            raise ValueError(f"unknown PX4 SITL profile {profile!r}")
        self.profile = profile
        allowance = PROFILES[profile]
        self.estimator_error_m = allowance.estimator_error_m
        self.estimator_height_error_m = allowance.estimator_height_error_m
        self.estimator_velocity_error_m_s = allowance.estimator_velocity_error_m_s
        self.obstacle_speed_margin_m_s = allowance.obstacle_speed_margin_m_s
        profile_params = (
            {**read_params_file(EXTERNAL_ODOMETRY_PARAMS), **SIH_SENSORS_OFF}
            if profile == "external_odometry"
            else {}
        )
        start_params = {**SIH_IMU_TUNING, **profile_params, **(start_params or {})}
        self.odometry = None
        self.instance, self._lock = _claim_instance()
        self.work_dir = Path(work_dir)
        self.work_dir.mkdir(parents=True, exist_ok=True)
        etc = self.work_dir / "etc"
        if not etc.exists():
            shutil.copytree(self.sitl / "etc", etc)
            for path in etc.rglob("*"):
                path.chmod(path.stat().st_mode | 0o200)
        i = self.instance
        lines = [f"mavlink stream -r {TRUTH_RATE_HZ:g} -s HIL_STATE_QUATERNION -u {19450 + i}"]
        lines += [f"param set {name} {value}" for name, value in (params or {}).items()]
        (etc / "extras.txt").write_text("\n".join(lines) + "\n")
        (etc / "logging").mkdir(exist_ok=True)
        (etc / "logging" / "logger_topics.txt").write_text(
            "".join(f"{topic} 0\n" for topic in (*self.LOG_TOPICS, *extra_log_topics))
        )
        self.truth = Truth(19410 + i)
        self.log_path = self.work_dir / "px4.log"
        self._log = self.log_path.open("w")
        self.proc = subprocess.Popen(
            ["bash", str(self.sitl / "run-sih.sh"), str(self.work_dir), str(i)],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env={
                **os.environ,
                **{f"PX4_PARAM_{k}": str(v) for k, v in (start_params or {}).items()},
            },
            start_new_session=True,  # its own process group: stopped as one
        )
        self.app_port = 14540 + i  # where PX4 sends its offboard/API link
        self.connection_url = f"udpin://127.0.0.1:{self.app_port}"
        # The mock's control socket, for what reads the truth the same way (the simulated
        # LiDAR): {"cmd": "status"} answered with ``status()``.
        self._status_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._status_sock.bind(("127.0.0.1", 0))
        self._status_sock.settimeout(0.2)
        self.control_port = self._status_sock.getsockname()[1]
        self._serving = True
        threading.Thread(target=self._serve_status, name="px4-status", daemon=True).start()

    # -- the same surface as MockPx4Process, where the tests need it ------------------------
    def wait_started(self, timeout_s: float = 60.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"PX4 SITL exited at start:\n{self.log()[-3000:]}")
            if self.truth.samples > 0 and "Startup script returned" in self.log():
                if self.profile == "external_odometry" and self.odometry is None:
                    from .processes import SimOdometryProcess

                    self.odometry = SimOdometryProcess(self.work_dir, self.control_port)
                return
            time.sleep(0.1)
        raise TimeoutError(f"PX4 SITL did not start in {timeout_s} s:\n{self.log()[-3000:]}")

    def _serve_status(self) -> None:
        while self._serving:
            try:
                _data, addr = self._status_sock.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            with contextlib.suppress(OSError):
                self._status_sock.sendto(json.dumps(self.status()).encode(), addr)

    @property
    def app_overrides(self) -> dict:
        """What the app's config needs for this PX4 (the odometry to forward)."""
        return {} if self.odometry is None else self.odometry.app_overrides()

    def status(self) -> dict:
        t = self.truth
        return {
            "ok": True,
            "t": t.t_s,
            "mode": t.mode,
            "armed": t.armed,
            "position_ned": list(t.position_ned),
            "velocity_ned": list(t.velocity_ned),
            "q": list(t.q),
        }

    def shell(self, *args: str, timeout_s: float = 10.0) -> str:
        """One PX4 shell command (``commander mode auto:loiter``, ``param set ...``)."""
        out = subprocess.run(
            [str(self.sitl / "bin" / "px4-client"), str(self.instance), *args],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            cwd=self.work_dir,
        )
        return out.stdout + out.stderr

    def fault(self, name: str, on: bool = True) -> None:
        """What a pilot or the world does to PX4, by the mock's names."""
        if name == "kick_offboard":  # the pilot's mode switch: PX4 to Hold
            self.shell("commander", "mode", "auto:loiter")
        elif name == "pilot_offboard":
            self.shell("commander", "mode", "offboard")
        elif name == "kill":
            self.stop()
        else:
            raise ValueError(f"PX4 SITL cannot drill {name!r}")

    def ground_station(self) -> GroundStation:
        """A listener on this PX4's GCS link, as QGroundControl (close it when done)."""
        return GroundStation(18570 + self.instance)

    def param(self, name: str) -> float:
        for line in self.shell("param", "show", name).splitlines():
            if f"{name} [" in line:
                return float(line.rsplit(":", 1)[1])
        raise KeyError(name)

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def ulogs(self) -> list[Path]:
        return sorted((self.work_dir / "log").rglob("*.ulg"))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.odometry is not None:
            self.odometry.stop()
            self.odometry = None
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        if not self._log.closed:
            self._log.close()
        self.truth.close()
        self._serving = False
        self._status_sock.close()
        if self._lock is not None:
            self._lock.close()
            self._lock = None
