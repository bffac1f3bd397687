"""A mocked PX4 autopilot speaking real MAVLink 2 over UDP (pymavlink), flying its own physics.

What MAVSDK sees is what PX4 would send for what this project uses: HEARTBEAT as a PX4
quadrotor with base and custom modes, AUTOPILOT_VERSION and HOME_POSITION on request, a
COMMAND_ACK for every COMMAND_LONG/COMMAND_INT (unsupported commands are refused, not ignored),
SYS_STATUS, EXTENDED_SYS_STATE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED and ODOMETRY at the
intervals asked with SET_MESSAGE_INTERVAL, parameters, TIMESYNC, arming, takeoff, land, Hold,
and OFFBOARD as PX4 does it: refused without a live setpoint stream, and a stream lost for
COM_OF_LOSS_T seconds falls back to Hold.

Copied from PX4 SITL (upstream main with SIH, measured; ``../shared/px4-sitl/README.md``):
- arming is denied (COMMAND_ACK DENIED, STATUSTEXT "Preflight Fail: heading estimate not
  stable") and SYS_STATUS's pre-arm bit (MAVSDK's ``is_armable``) is off until the estimator
  has converged, ``estimator_ready_s`` (4 s) after start; its heading is
  ``heading_alignment_deg`` (1.5) off until then and aligns in one announced reset
  (ODOMETRY's reset_counter counts it), as PX4's EKF resets its attitude on the ground;
- a new flight mode or arming state shows only in the next 1 Hz HEARTBEAT;
- takeoff is done, and Hold entered, within ``NAV_MC_ALT_RAD`` (0.8 m) of the altitude asked;
- ODOMETRY comes on PX4's schedule: 100 Hz asked is one every 11.7 ms;
- optional stalls (``stall_every_s``, ``stall_s``): nothing is sent and the simulated clock
  stands still, as SIH's lockstep does on a busy machine (gaps of ~105 ms in ODOMETRY while
  the simulated time advanced 8-16 ms);
- estimator noise (``odometry_noise_m``), a height bias (``odometry_height_bias_m``), resets
  (the ``estimator_reset`` drill: the estimate jumps and ODOMETRY's reset_counter counts);
- the rate loop as identified on SIH: a 0.05 s dead time, then a 0.04 s first-order lag,
  motors 0.05 s; and a nonlinear thrust curve (``vehicle.py``);
- optionally (``estimator="sih"``, ``--estimator sih``) an estimate that drifts as PX4's EKF
  did on SIH: velocity 0.3 m/s, heading 6 deg, tilt 1.5 deg (``estimator_error.py``);
- or (``estimator="external"``) an EKF fed the companion's ODOMETRY (estimator type VISION),
  with GPS and magnetometer off: it follows that odometry, resets to it, dead-reckons through
  its gaps and loses its position after 5 s without it (``vision_estimator.py``); no
  arming before it has fused some, and Takeoff ends in Hold only once an EKF origin is set
  (SET_GPS_GLOBAL_ORIGIN, answered with GPS_GLOBAL_ORIGIN), as on PX4 SITL;
- ESTIMATOR_STATUS's flags as PX4 sends them (511 with a position, 229 without), and the
  EKF2 parameters of the profile (EKF2_EV_CTRL, EKF2_GPS_CTRL, ...) as INT32.

Not copied: PX4's EKF itself (the mock's estimate is the truth plus what is asked for), its
attitude and position controllers (Hold and
takeoff use a simple position controller, ``autopilot_control.py``), RC and its failsafes
other than the offboard-loss one, geofence, battery, missions, and PX4's own STATUSTEXT
beyond the arming denial. STATUSTEXT from the companion is recorded (``status``'s
``statustexts_received``), not forwarded: PX4 forwards it to its GCS link, which the mock has
not (``sitl_tests/test_ground_station.py`` shows PX4 doing it).

Faults for tests arrive on a JSON control socket (UDP, loopback): drop the link, freeze
odometry, kick out of offboard, refuse arming, jump the estimate. The same socket answers
status queries.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import select
import socket
import struct
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from .autopilot_control import hold_position
from .estimator_error import EstimatorDrift, EstimatorDriftConfig
from .scene import yaw_matrix
from .vehicle import VehicleConfig, VehiclePhysics, quat_to_rot, rot_to_quat
from .vision_estimator import EKF2_DEFAULTS, EKF2_EXTERNAL, VisionEstimator

# PX4's default rate limits [deg/s], as PX4 SITL reports them (`param show MC_ROLLRATE_MAX`).
PX4_DEFAULT_RATE_MAX_DEG_S = {"MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0,
                              "MC_YAWRATE_MAX": 200.0}  # fmt: skip

# PX4 custom modes: custom_mode = main << 16 | sub << 24.
MAIN_MANUAL, MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 1, 3, 4, 6
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_LAND = 1, 2, 3, 6
MODE_NAMES = {
    (MAIN_MANUAL, 0): "MANUAL",
    (MAIN_POSCTL, 0): "POSCTL",
    (MAIN_AUTO, SUB_READY): "AUTO.READY",
    (MAIN_AUTO, SUB_TAKEOFF): "AUTO.TAKEOFF",
    (MAIN_AUTO, SUB_LOITER): "AUTO.LOITER",
    (MAIN_AUTO, SUB_LAND): "AUTO.LAND",
    (MAIN_OFFBOARD, 0): "OFFBOARD",
}

DEFAULT_INTERVALS_S = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.05,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.1,
    mav.MAVLINK_MSG_ID_ODOMETRY: 1.0 / 30.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    # PX4 SITL's API link streams ATTITUDE_TARGET at about 10 Hz (79 in 8 s, measured).
    mav.MAVLINK_MSG_ID_ATTITUDE_TARGET: 0.1,
    mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 0.5,
}
# ESTIMATOR_STATUS flags as PX4 SITL sent them: with a position (all of bits 0-8), and
# without one (attitude, vertical velocity and position, constant-position mode).
FLAGS_WITH_POSITION = 511
FLAGS_WITHOUT_POSITION = 229

SO_TIMESTAMPNS = 35  # Linux; not exported by Python's socket module
ALL_SENSORS = 0x3FFFFFFF  # every MAV_SYS_STATUS_SENSOR bit, MAV_SYS_STATUS_PREARM_CHECK included
PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK


@dataclass
class MockConfig:
    mavlink_port: int
    control_port: int
    physics_rate_hz: float = 500.0
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    odometry_noise_m: float = 0.0
    odometry_delay_s: float = 0.0
    offboard_loss_timeout_s: float = 1.0  # COM_OF_LOSS_T
    takeoff_altitude_m: float = 2.5  # MIS_TAKEOFF_ALT
    setpoint_fresh_s: float = 0.5  # a stream older than this cannot enter OFFBOARD
    duration_s: float | None = None
    start_north_east_m: tuple[float, float] = (0.0, 0.0)  # on the ground (NED z = 0)
    start_yaw_rad: float = 0.0
    # What PX4 does that a mock easily gets wrong (measured on PX4 SITL, see the docstring):
    estimator_ready_s: float = 4.0  # arming denied, not armable, until the EKF has converged
    # Until then its heading is this far off; at convergence it aligns in one reset, with
    # reset_counter counting it (PX4 SITL: its attitude turned 0.2-1.8 deg in resets on the
    # ground at every start, reset_counter 4 -> 11; a companion that took that for a
    # translation, or dropped the static points for it, was wrong in flight).
    heading_alignment_deg: float = 1.5
    takeoff_acceptance_m: float = 0.8  # NAV_MC_ALT_RAD: takeoff is done this far below
    odometry_interval_scale: float = 1.17  # 100 Hz asked, one every 11.7 ms sent
    stall_every_s: float | None = None  # mean time between stalls of the whole simulator
    stall_s: float = 0.1  # a stall's length: nothing is sent, simulated time stands still
    odometry_height_bias_m: float = 0.0  # the estimate's height minus the truth (NED z)
    # sih: the estimate drifts as PX4's EKF did (estimator_error.py); external: it follows
    # the companion's ODOMETRY (vision_estimator.py)
    estimator: str = "none"
    ev_delay_s: float = 0.03  # EKF2_EV_DELAY, with estimator external
    # AUTOPILOT_VERSION's USB (vendor, product) ids: PX4 SITL reports (0, 0), as measured;
    # a flight controller its board's (a Pixhawk 6X: 0x3185, 0x0035). app/simulation.py.
    usb_ids: tuple[int, int] = (0, 0)


class MockPX4:
    """One simulated vehicle with its MAVLink endpoint and control socket."""

    def __init__(self, config: MockConfig) -> None:
        self.config = config
        self.physics = VehiclePhysics(config.vehicle)
        north, east = config.start_north_east_m
        self.physics.position_ned = np.array([north, east, 0.0])
        half = config.start_yaw_rad / 2
        self.physics.q = np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
        self.link = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{config.mavlink_port}",
            source_system=1,
            source_component=1,
            dialect="common",
        )
        self.mav: mav.MAVLink = self.link.mav
        self._bind_source_port()
        self.control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.control.bind(("127.0.0.1", config.control_port))
        self.control.setblocking(False)
        self.t0 = time.monotonic()
        self.armed = False
        self.main_mode, self.sub_mode = MAIN_AUTO, SUB_READY
        self.intervals = dict(DEFAULT_INTERVALS_S)
        self.next_send = dict.fromkeys(self.intervals, 0.0)
        self.params = {
            "MIS_TAKEOFF_ALT": config.takeoff_altitude_m,
            "COM_OF_LOSS_T": config.offboard_loss_timeout_s,
            # PX4's belief, not the truth (``vehicle.hover_throttle``): its default.
            "MPC_THR_HOVER": 0.5,
            "NAV_MC_ALT_RAD": config.takeoff_acceptance_m,
            **PX4_DEFAULT_RATE_MAX_DEG_S,
            **(EKF2_EXTERNAL if config.estimator == "external" else EKF2_DEFAULTS),
            "EKF2_EV_DELAY": config.ev_delay_s * 1e3,
        }
        self.vision = VisionEstimator(config.ev_delay_s) if config.estimator == "external" else None
        self.ekf_origin: tuple[int, int, int] | None = None
        self.reset_counter = 0
        self._heading_aligned = self.config.heading_alignment_deg == 0.0
        # The estimator_glitch drill: (until, position offset, velocity offset), unannounced.
        self.glitch: tuple[float, np.ndarray, np.ndarray] | None = None
        self.estimate_offset_ned = np.array([0.0, 0.0, config.odometry_height_bias_m])
        self.drift = (
            EstimatorDrift(EstimatorDriftConfig(), config.vehicle.seed)
            if config.estimator == "sih"
            else None
        )
        self._stall_rng = np.random.default_rng(1)
        self.stalls = 0
        self.faults = {
            "drop_link": False,
            "freeze_odometry": False,
            "refuse_arming": False,
        }
        self.hold_target = self.physics.position_ned.copy()
        self.hold_yaw = config.start_yaw_rad
        self.setpoint_time: float | None = None
        self.setpoint_rates = np.zeros(3)
        self._last_control: tuple[np.ndarray, float] = (np.zeros(3), 0.0)
        self.setpoint_throttle = 0.0
        self.setpoint_count = 0
        self.setpoint_resends = 0
        self._last_setpoint_values: tuple | None = None
        self.events: list[dict] = []
        self.received_status_texts: list[dict] = []  # STATUSTEXT from the companion
        self.odometry_queue: deque[tuple[float, bytes]] = deque()
        self.frozen_odometry: dict | None = None
        self.last_odometry_sent: float | None = None
        self.latencies_s: deque[float] = deque(maxlen=20000)
        self.setpoint_arrivals: deque[float] = deque(maxlen=20000)
        self.gcs_heartbeat_time: float | None = None
        self.land_time: float | None = None
        self.min_altitude_in_offboard = math.inf
        self._after_ack: list = []

    def _bind_source_port(self) -> None:
        """Bind the sending socket now, and never to the app's own port: a port just freed
        by the test harness is exactly what the kernel may hand out next as ephemeral."""
        for _ in range(20):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", 0))
            if sock.getsockname()[1] != self.config.mavlink_port:
                break
            sock.close()
        sock.setblocking(False)
        self.link.port.close()
        self.link.port = sock
        self.link.fd = sock.fileno()

    # -- time and bookkeeping -------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic() - self.t0

    def event(self, kind: str, **data: object) -> None:
        record = {"t": round(self.now(), 4), "event": kind, **data}
        self.events.append(record)
        print(json.dumps(record), flush=True)

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get((self.main_mode, self.sub_mode), f"{self.main_mode}.{self.sub_mode}")

    def set_mode(self, main: int, sub: int, reason: str) -> None:
        if (main, sub) != (self.main_mode, self.sub_mode):
            old = self.mode_name
            self.main_mode, self.sub_mode = main, sub
            self.event("mode", old=old, new=self.mode_name, reason=reason)
            if main == MAIN_AUTO and sub == SUB_LOITER:
                self.hold_target = self.physics.position_ned.copy()
                self.hold_target[2] = (
                    min(self.hold_target[2], -0.5) if not self.physics.on_ground else 0.0
                )
                self.hold_yaw = self._yaw()
            # As PX4: the new mode shows in the next 1 Hz HEARTBEAT, not at once.

    def _yaw(self) -> float:
        R = self.physics.R
        return math.atan2(R[1, 0], R[0, 0])

    # -- MAVLink out ------------------------------------------------------------------------
    def send(self, msg: mav.MAVLink_message) -> None:
        if self.faults["drop_link"]:
            return
        with contextlib.suppress(OSError):  # nobody listening yet; PX4 keeps sending too
            self.link.mav.send(msg)

    def _send_heartbeat(self) -> None:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        custom = (self.main_mode << 16) | (self.sub_mode << 24)
        state = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        self.send(
            self.mav.heartbeat_encode(
                mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, custom, state
            )
        )

    def _odometry_message(self) -> mav.MAVLink_message:
        p = self.physics
        rng = p._rng
        noise = self.config.odometry_noise_m
        pos, vel, q = p.position_ned, p.velocity_ned, p.q
        if self.drift is not None:
            pos, vel, R = self.drift.apply(pos, vel, p.R)
            q = rot_to_quat(R)
        if self.vision is not None:
            pos, vel, R = self.vision.estimate(self.now(), pos, vel, p.R)
            q = rot_to_quat(R)
        if not self.estimator_ready:
            misaligned = yaw_matrix(math.radians(self.config.heading_alignment_deg))
            q = rot_to_quat(misaligned @ quat_to_rot(q))
        elif not self._heading_aligned:
            self._heading_aligned = True
            self.reset_counter += 1
        pos = pos + self.estimate_offset_ned
        if self.glitch is not None and self.now() < self.glitch[0]:
            pos, vel = pos + self.glitch[1], vel + self.glitch[2]
        pos = pos + (rng.normal(0.0, noise, 3) if noise > 0 else 0.0)
        vel = vel + (rng.normal(0.0, noise, 3) if noise > 0 else 0.0)
        # PX4 fills the pose covariance's diagonal with its EKF's variances (the velocity's
        # too; the mock leaves that unknown, which MAVLink marks with a NaN first).
        pose_cov = [0.0] * 21
        variance = noise**2 + (0.0 if self.drift is None else self.drift.position_variance_m2())
        for i in (0, 6, 11):
            pose_cov[i] = variance
        nan_cov = [math.nan] * 21
        return self.mav.odometry_encode(
            int(self.now() * 1e6),
            mav.MAV_FRAME_LOCAL_NED,
            mav.MAV_FRAME_BODY_FRD,
            *map(float, pos),
            [float(x) for x in q],
            *map(float, vel),  # NED, as current PX4 sends it
            *map(float, p.rates_frd),
            pose_cov,
            nan_cov,
            (self.reset_counter + (0 if self.vision is None else self.vision.resets)) % 256,
            mav.MAV_ESTIMATOR_TYPE_AUTOPILOT,  # what PX4 SITL reports (8)
            100,
        )

    def _send_stream(self, msg_id: int) -> None:
        p = self.physics
        t_ms = int(self.now() * 1000)
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            self._send_heartbeat()
        elif msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
            # The pre-arm bit is MAVSDK's health is_armable: off until the EKF is ready.
            health = ALL_SENSORS if self.estimator_ready else ALL_SENSORS & ~PREARM_CHECK
            self.send(
                self.mav.sys_status_encode(
                    ALL_SENSORS, ALL_SENSORS, health, 200, 16000, 500, 90, 0, 0, 0, 0, 0, 0
                )
            )
        elif msg_id == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            self.send(self.mav.extended_sys_state_encode(0, self._landed_state()))
        elif msg_id == mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            self.send(
                self.mav.attitude_quaternion_encode(
                    t_ms, *map(float, p.q), *map(float, p.rates_frd)
                )
            )
        elif msg_id == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self.send(
                self.mav.local_position_ned_encode(
                    t_ms, *map(float, p.position_ned), *map(float, p.velocity_ned)
                )
            )
        elif msg_id == mav.MAVLINK_MSG_ID_ODOMETRY:
            self._queue_odometry()
        elif msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION:
            self._send_home()
        elif msg_id == mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            flags = FLAGS_WITH_POSITION if self.has_position else FLAGS_WITHOUT_POSITION
            self.send(self.mav.estimator_status_encode(
                int(self.now() * 1e6), flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.01,
            ))  # fmt: skip
        elif msg_id == mav.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            # What the controller in charge commands (PX4's own, or the offboard setpoint).
            rates, throttle = self._last_control
            self.send(
                self.mav.attitude_target_encode(
                    t_ms, 0, [float(x) for x in p.q], *map(float, rates), float(throttle)
                )
            )

    def _queue_odometry(self) -> None:
        if self.faults["freeze_odometry"]:
            return  # the estimator stopped publishing
        msg = self._odometry_message()
        self.odometry_queue.append((self.now() + self.config.odometry_delay_s, msg))

    def _flush_odometry(self) -> None:
        now = self.now()
        while self.odometry_queue and self.odometry_queue[0][0] <= now:
            _, msg = self.odometry_queue.popleft()
            self.send(msg)
            self.last_odometry_sent = time.monotonic()

    def _send_home(self) -> None:
        self.send(
            self.mav.home_position_encode(
                473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0, 0, 0
            )
        )

    def _landed_state(self) -> int:
        if self.physics.on_ground:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.main_mode == MAIN_AUTO and self.sub_mode == SUB_TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        if self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LAND:
            return mav.MAV_LANDED_STATE_LANDING
        return mav.MAV_LANDED_STATE_IN_AIR

    # -- MAVLink in -------------------------------------------------------------------------
    def _ack(self, command: int, result: int, msg: mav.MAVLink_message) -> None:
        self.send(
            self.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def handle(self, msg: mav.MAVLink_message, arrival: float | None = None) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.gcs_heartbeat_time = self.now()
        elif kind == "STATUSTEXT":
            # What a companion tells the pilot; PX4 forwards it to the GCS link (MAV_x_FORWARD).
            self.received_status_texts.append({
                "t_s": self.now(), "severity": int(msg.severity),
                "text": msg.text.rstrip("\x00") if isinstance(msg.text, str) else str(msg.text),
                "source": [msg.get_srcSystem(), msg.get_srcComponent()],
            })  # fmt: skip
            del self.received_status_texts[:-100]
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            if getattr(msg, "target_system", 1) in (0, 1):
                self._after_ack: list = []
                self._ack(msg.command, self._command(msg), msg)
                for send in self._after_ack:  # as PX4: the ACK first, then what was asked for
                    send()
        elif kind == "SET_ATTITUDE_TARGET":
            self._setpoint(msg, arrival)
        elif kind == "ODOMETRY":
            self._vision_odometry(msg)
        elif kind == "SET_GPS_GLOBAL_ORIGIN":
            if msg.target_system in (0, 1):
                self.ekf_origin = (int(msg.latitude), int(msg.longitude), int(msg.altitude))
                self.event("ekf_origin", latitude=msg.latitude, longitude=msg.longitude,
                           altitude_mm=msg.altitude)  # fmt: skip
                self.send(
                    self.mav.gps_global_origin_encode(*self.ekf_origin, int(self.now() * 1e6))
                )
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                self.send(self.mav.timesync_encode(int(time.monotonic() * 1e9), msg.ts1))
        elif kind == "PARAM_REQUEST_LIST":
            for index, name in enumerate(self.params):
                self._send_param(name, index)
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id.rstrip("\x00") if msg.param_index < 0 else None
            names = list(self.params)
            if name is None and 0 <= msg.param_index < len(names):
                name = names[msg.param_index]
            if name in self.params:
                self._send_param(name, names.index(name))
        elif kind == "PARAM_SET":
            name = msg.param_id.rstrip("\x00")
            if name in self.params:
                if isinstance(self.params[name], int):
                    self.params[name] = struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
                else:
                    self.params[name] = float(msg.param_value)
                self._send_param(name, list(self.params).index(name))

    def _vision_odometry(self, msg: mav.MAVLink_message) -> None:
        """The companion's external odometry, as EKF2 takes it: VISION (or VIO, MOCAP...) in
        LOCAL_FRD or LOCAL_NED; the rest (PX4's own type) is not fused."""
        if self.vision is None or msg.estimator_type == mav.MAV_ESTIMATOR_TYPE_AUTOPILOT:
            return
        if msg.frame_id not in (mav.MAV_FRAME_LOCAL_FRD, mav.MAV_FRAME_LOCAL_NED):
            self.event("odometry_frame_refused", frame_id=int(msg.frame_id))
            return
        R = quat_to_rot(np.array(msg.q, dtype=float))
        self.vision.on_vision(self.now(), np.array([msg.x, msg.y, msg.z]), R, msg.reset_counter)

    @property
    def has_position(self) -> bool:
        """Whether the EKF has a position (local_position valid): converged, and with
        external odometry also aided by it."""
        if not self.estimator_ready:
            return False
        return self.vision is None or self.vision.aided(self.now())

    def _send_param(self, name: str, index: int) -> None:
        value = self.params[name]
        if isinstance(value, int):  # PX4 sends INT32 bytewise (MAVLink's param encoding)
            kind, wire = mav.MAV_PARAM_TYPE_INT32, struct.unpack("<f", struct.pack("<i", value))[0]
        else:
            kind, wire = mav.MAV_PARAM_TYPE_REAL32, float(value)
        self.send(self.mav.param_value_encode(name.encode(), wire, kind, len(self.params), index))

    def _receive_forever(self) -> None:
        """Read the link on a thread of its own. Each datagram carries the kernel's arrival
        time (SO_TIMESTAMPNS), so what the mock measures is the wire, not its own scheduling:
        on a loaded 2-core machine the mock's threads can wait milliseconds for a CPU."""
        sock = self.link.port
        kernel_stamps = True
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        except OSError:
            kernel_stamps = False
        while not self._stop_rx:
            try:
                ready, _, _ = select.select([sock], [], [], 0.1)
                if not ready:
                    continue
                data, ancillary, _flags, _addr = sock.recvmsg(65535, 256)
            except OSError:
                continue
            arrival = time.monotonic()
            if kernel_stamps:
                for level, kind, payload in ancillary:
                    if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                        sec, nsec = struct.unpack("qq", payload[:16])
                        arrival -= time.time() - (sec + nsec * 1e-9)
            try:
                messages = self.mav.parse_buffer(data) or []
            except Exception:  # a corrupt datagram: PX4 drops it too
                continue
            for msg in messages:
                self._rx.put((arrival, msg))

    def _setpoint(self, msg: mav.MAVLink_message, arrival: float | None = None) -> None:
        if msg.target_system not in (0, 1):
            return
        # Body rates + thrust with the attitude ignored: the only offboard mode used here.
        if not msg.type_mask & mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            return
        now = self.now()
        rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust)
        self.setpoint_time = now
        self.setpoint_rates = np.array(rates[:3])
        self.setpoint_throttle = float(msg.thrust)
        self.setpoint_count += 1
        # MAVSDK re-sends the last setpoint at 20 Hz by itself: a bit-identical copy is such a
        # resend (a new tick's floats always differ), and says nothing about the app's loop.
        if rates == self._last_setpoint_values:
            self.setpoint_resends += 1
            return
        self._last_setpoint_values = rates
        arrival = time.monotonic() if arrival is None else arrival
        self.setpoint_arrivals.append(arrival)
        if self.last_odometry_sent is not None:
            self.latencies_s.append(arrival - self.last_odometry_sent)

    def _command(self, msg: mav.MAVLink_message) -> int:
        c = msg.command
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(msg.param1 > 0.5)
        if c == mav.MAV_CMD_DO_SET_MODE:
            return self._do_set_mode(int(msg.param2), int(msg.param3))
        if c == mav.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
            self.set_mode(MAIN_AUTO, SUB_TAKEOFF, "takeoff command")
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_NAV_LAND:
            self.set_mode(MAIN_AUTO, SUB_LAND, "land command")
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(msg.param1), msg.param2)
        if c == mav.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(int(msg.param1))
        if c == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._after_ack.append(self._send_autopilot_version)
            return mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_GET_HOME_POSITION:
            self._after_ack.append(self._send_home)
            return mav.MAV_RESULT_ACCEPTED
        self.event("command_refused", command=int(c))
        return mav.MAV_RESULT_UNSUPPORTED

    @property
    def estimator_ready(self) -> bool:
        """Converged (PX4: "Ready for takeoff"); with external odometry, once it is fused."""
        ready = self.now() >= self.config.estimator_ready_s
        return ready and (self.vision is None or self.vision.aided(self.now()))

    def status_text(self, severity: int, text: str) -> None:
        self.send(self.mav.statustext_encode(severity, text.encode()[:50]))

    def _arm(self, arm: bool) -> int:
        if arm:
            if self.faults["refuse_arming"]:
                self.event("arming_refused", reason="fault injected")
                self._after_ack.append(
                    lambda: self.status_text(mav.MAV_SEVERITY_CRITICAL, "Arming denied (drill)")
                )
                return mav.MAV_RESULT_DENIED
            if not self.estimator_ready:
                self.event("arming_refused", reason="estimator not ready")
                self._after_ack.append(
                    lambda: self.status_text(
                        mav.MAV_SEVERITY_CRITICAL, "Preflight Fail: heading estimate not stable"
                    )
                )
                return mav.MAV_RESULT_DENIED
            if not self.armed:
                self.armed = True
                self.event("armed")
            return mav.MAV_RESULT_ACCEPTED
        if not self.physics.on_ground:
            return mav.MAV_RESULT_DENIED  # PX4 refuses a normal disarm in the air
        if self.armed:
            self.armed = False
            self.event("disarmed")
        return mav.MAV_RESULT_ACCEPTED

    def _do_set_mode(self, main: int, sub: int) -> int:
        if main == MAIN_OFFBOARD:
            fresh = (
                self.setpoint_time is not None
                and self.now() - self.setpoint_time <= self.config.setpoint_fresh_s
            )
            if not fresh:
                self.event("offboard_refused", reason="no setpoint stream")
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
            self.set_mode(MAIN_OFFBOARD, 0, "offboard requested")
            return mav.MAV_RESULT_ACCEPTED
        if (main, sub) in MODE_NAMES:
            self.set_mode(main, sub, "mode requested")
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_UNSUPPORTED

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in DEFAULT_INTERVALS_S:
            return mav.MAV_RESULT_UNSUPPORTED
        if interval_us == 0:
            self.intervals[msg_id] = DEFAULT_INTERVALS_S[msg_id]
        elif interval_us < 0:
            self.intervals[msg_id] = math.inf
        else:
            self.intervals[msg_id] = max(interval_us * 1e-6, 0.002)
        self.next_send[msg_id] = self.now()
        self.event("interval", message=msg_id, interval_s=self.intervals[msg_id])
        return mav.MAV_RESULT_ACCEPTED

    def _request_message(self, msg_id: int) -> int:
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._after_ack.append(self._send_autopilot_version)
        elif msg_id in DEFAULT_INTERVALS_S:
            self._after_ack.append(lambda: self._send_stream(msg_id))
        else:
            return mav.MAV_RESULT_UNSUPPORTED
        return mav.MAV_RESULT_ACCEPTED

    def _send_autopilot_version(self) -> None:
        caps = (
            mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        )
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 release
        self.send(
            self.mav.autopilot_version_encode(
                caps,
                version,
                0,
                0,
                1,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                *self.config.usb_ids,
                0x4D4F434B,
                [0] * 18,
            )
        )

    # -- control socket ---------------------------------------------------------------------
    def _poll_control(self) -> None:
        while True:
            try:
                data, addr = self.control.recvfrom(65536)
            except BlockingIOError:
                return
            try:
                request = json.loads(data)
                reply = self._control(request)
            except Exception as exc:  # a test's typo must not take the vehicle down
                reply = {"ok": False, "error": str(exc)}
            self.control.sendto(json.dumps(reply).encode(), addr)

    def _control(self, request: dict) -> dict:
        cmd = request.get("cmd")
        if cmd == "status":
            return {"ok": True, **self.status()}
        if cmd == "fault":
            name = request["name"]
            if name == "kick_offboard":
                if self.main_mode == MAIN_OFFBOARD:
                    self.set_mode(MAIN_POSCTL, 0, "pilot switch (injected)")
                return {"ok": True}
            if name == "estimator_reset":
                # The EKF's estimate jumps (a GPS or height reset) and says so in ODOMETRY.
                self.estimate_offset_ned = self.estimate_offset_ned + np.array(request["jump_m"])
                self.reset_counter += 1
                self.event("estimator_reset", jump_m=request["jump_m"])
                return {"ok": True}
            if name == "estimator_glitch":
                # The estimate goes wrong for a while and does not say so (reset_counter
                # unchanged): what a failing sensor or a bad fusion does.
                self.glitch = (
                    self.now() + float(request.get("seconds", 1.5)),
                    np.array(request.get("offset_m", [0.0, 0.0, 0.0]), dtype=float),
                    np.array(request.get("velocity_m_s", [0.0, 0.0, 0.0]), dtype=float),
                )
                self.event("estimator_glitch", **{k: v for k, v in request.items() if k != "cmd"})
                return {"ok": True}
            if name == "pilot_offboard":
                # The pilot's RC switch: PX4 applies the same stream check as for a command.
                accepted = self._do_set_mode(MAIN_OFFBOARD, 0) == mav.MAV_RESULT_ACCEPTED
                return {"ok": accepted}
            if name not in self.faults:
                return {"ok": False, "error": f"unknown fault {name}"}
            self.faults[name] = bool(request.get("on", True))
            self.event("fault", name=name, on=self.faults[name])
            return {"ok": True}
        if cmd == "events":
            return {"ok": True, "events": self.events}
        if cmd == "latency":
            if request.get("reset"):
                self.latencies_s.clear()
                self.setpoint_arrivals.clear()
                self.setpoint_resends = 0
                return {"ok": True}
            lat = np.array(self.latencies_s) * 1e3
            intervals = np.diff(np.array(self.setpoint_arrivals))
            period = float(request.get("period_s", np.median(intervals) if intervals.size else 0))
            err = np.abs(intervals - period) * 1e3

            def pct(a: np.ndarray) -> dict:
                if not a.size:
                    return {"count": 0}
                return {
                    "count": int(a.size),
                    "p50": float(np.percentile(a, 50)),
                    "p99": float(np.percentile(a, 99)),
                    "max": float(a.max()),
                }

            hist = np.histogram(intervals * 1e3, bins=np.arange(0.0, 30.5, 0.5))[0]
            return {
                "ok": True,
                "interval_histogram_ms_0_5": hist.tolist(),
                "latency_ms": pct(lat),
                "period_error_ms": pct(err),
                "resends": self.setpoint_resends,
            }
        return {"ok": False, "error": f"unknown cmd {cmd}"}

    def status(self) -> dict:
        p = self.physics
        R = quat_to_rot(p.q)
        return {
            "t": self.now(),
            "mode": self.mode_name,
            "armed": self.armed,
            "on_ground": p.on_ground,
            "position_ned": p.position_ned.tolist(),
            "velocity_ned": p.velocity_ned.tolist(),
            "yaw_rad": math.atan2(R[1, 0], R[0, 0]),
            "q": p.q.tolist(),
            "thrust_n": p.thrust_n,
            "setpoint_count": self.setpoint_count,
            "min_altitude_in_offboard_m": (
                None if math.isinf(self.min_altitude_in_offboard) else self.min_altitude_in_offboard
            ),
            "setpoint_age_s": None
            if self.setpoint_time is None
            else self.now() - self.setpoint_time,
            "faults": self.faults,
            "stalls": self.stalls,
            "estimator_ready": self.estimator_ready,
            "intervals_s": {str(k): v for k, v in self.intervals.items()},
            "statustexts_received": self.received_status_texts[-20:],
        }

    # -- the loop ---------------------------------------------------------------------------
    def _flight_control(self, now: float) -> tuple[np.ndarray, float]:
        p = self.physics
        if not self.armed:
            return np.zeros(3), 0.0
        landing = self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LAND
        if self.vision is not None and not p.on_ground and not self.has_position and not landing:
            self.set_mode(MAIN_AUTO, SUB_LAND, "failsafe: no position estimate")
        if self.main_mode == MAIN_OFFBOARD:
            age = math.inf if self.setpoint_time is None else now - self.setpoint_time
            if age > self.params["COM_OF_LOSS_T"]:
                self.set_mode(MAIN_AUTO, SUB_LOITER, "offboard setpoints lost (failsafe)")
            else:
                return self.setpoint_rates, self.setpoint_throttle
        if self.main_mode == MAIN_AUTO and self.sub_mode == SUB_TAKEOFF:
            target = self.hold_target.copy()
            target[2] = -float(self.params["MIS_TAKEOFF_ALT"])
            if p.on_ground:
                self.hold_target = p.position_ned.copy()
                self.hold_yaw = self._yaw()
            # Without GPS, PX4 holds a position only with an EKF origin; until one is set
            # its Takeoff never ends (PX4 SITL, docs/px4.md).
            has_origin = self.vision is None or self.ekf_origin is not None
            near = abs(p.position_ned[2] - target[2]) < self.params["NAV_MC_ALT_RAD"]
            if near and has_origin:
                self.set_mode(MAIN_AUTO, SUB_LOITER, "takeoff complete")
            return hold_position(p, target, self.hold_yaw)
        if self.main_mode == MAIN_AUTO and self.sub_mode == SUB_LAND:
            target = p.position_ned.copy()
            target[2] = p.position_ned[2] + 0.7
            if p.on_ground:
                self.land_time = self.land_time or now
                if now - self.land_time > 1.0:
                    self.armed = False
                    self.event("disarmed", reason="landed")
                return np.zeros(3), 0.0
            return hold_position(p, target, self._yaw(), max_climb_m_s=0.7)
        if p.on_ground:
            return np.zeros(3), 0.0
        return hold_position(p, self.hold_target, self.hold_yaw)

    def _stall_due(self, dt: float) -> bool:
        every = self.config.stall_every_s
        return every is not None and self._stall_rng.random() < dt / every

    def run(self) -> None:
        dt = 1.0 / self.config.physics_rate_hz
        next_tick = time.monotonic()
        self.event("started", mavlink_port=self.config.mavlink_port)
        self._rx: queue.SimpleQueue = queue.SimpleQueue()
        self._stop_rx = False
        # The receiver stamps arrivals only once it holds the GIL: hand it over quickly.
        sys.setswitchinterval(0.0002)
        threading.Thread(target=self._receive_forever, name="mavlink-rx", daemon=True).start()
        while self.config.duration_s is None or self.now() < self.config.duration_s:
            now = self.now()
            while True:
                try:
                    arrival, msg = self._rx.get_nowait()
                except queue.Empty:
                    break
                if not self.faults["drop_link"]:
                    self.handle(msg, arrival)
            self._poll_control()
            rates, throttle = self._flight_control(now)
            self._last_control = (rates, throttle)
            self.physics.step(dt, np.asarray(rates, float), throttle, self.armed)
            if self.vision is not None:
                self.vision.record_truth(self.now(), self.physics.position_ned, self.physics.R)
            if self.drift is not None and self.armed:
                self.drift.step(dt)
            if self.main_mode == MAIN_OFFBOARD:
                self.min_altitude_in_offboard = min(
                    self.min_altitude_in_offboard, -self.physics.position_ned[2]
                )
            for msg_id, interval in self.intervals.items():
                if now >= self.next_send[msg_id]:
                    self._send_stream(msg_id)
                    if msg_id == mav.MAVLINK_MSG_ID_ODOMETRY:
                        interval *= self.config.odometry_interval_scale
                    self.next_send[msg_id] += interval
                    if self.next_send[msg_id] < now:
                        self.next_send[msg_id] = now + interval
            self._flush_odometry()
            next_tick += dt
            if self._stall_due(dt):
                # SIH's lockstep on a busy machine: the whole simulator stands still, and its
                # clock with it (now() excludes the stall), then goes on where it was.
                time.sleep(self.config.stall_s)
                self.t0 += self.config.stall_s
                next_tick += self.config.stall_s
                self.stalls += 1
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_tick = time.monotonic()
