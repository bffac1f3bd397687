"""The PX4 edge: MAVSDK (the ``mavsdk`` 4.x native binding) to and from core types; what
PX4's messages become is px4_messages.py.

Frames (docs/design.md, "Conventions"): position local NED, quaternion body FRD -> NED,
velocity NED although MAVSDK calls the field ``velocity_body``, angular velocity body FRD.
MAVSDK reports the frame ids as UNDEF, so they are not read.

Telemetry arrives on MAVSDK's own thread through callbacks; each callback only replaces one
immutable "latest" value (a slow consumer never builds a queue) and, for odometry, wakes the
asyncio loop. The setpoint goes out through the plugin's direct call: the asyncio wrapper
hops through a thread-pool executor for every call (see ``companion bench loop``).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..odometry.frames import VisionOdometry
from ..odometry.mavlink import odometry_json
from .px4_messages import (
    AutopilotIdentity,
    Odometry,
    estimator_flags_from_json,
    odometry_from_mavlink_json,
    odometry_from_mavsdk,
    origin_from_json,
    px4_thrust_from_json,
)

log = logging.getLogger("companion.px4")


@dataclass(frozen=True)
class Px4Status:
    connected: bool
    flight_mode: str
    armed: bool
    landed_state: str
    health_ok: bool
    armable: bool = False  # MAVSDK health: PX4's preflight checks pass
    local_position_ok: bool = False


class Px4Link:
    """Connection, telemetry, commands and the setpoint path to one PX4."""

    def __init__(self, connection_url: str) -> None:
        self.url = connection_url
        self._lock = threading.Lock()
        self.odometry: Odometry | None = None
        self.odometry_count = 0
        self._flight_mode = "UNKNOWN"
        self._armed = False
        self._landed = "UNKNOWN"
        self._health_ok = False
        self._armable = False
        self._local_position_ok = False
        self.status_texts: deque[tuple[float, str, str]] = deque(maxlen=50)
        self.status_text_count = 0
        self._connected = False
        self._wake: Callable[[], None] | None = None
        self._mavsdk = None
        self._system = None
        # PX4's own collective thrust setpoint (ATTITUDE_TARGET, ~10 Hz on the API link):
        # (received_s, thrust 0..1), what PX4 commands while it flies the vehicle itself.
        self.px4_thrust: tuple[float, float] | None = None
        # ESTIMATOR_STATUS's flags (PX4's EKF: which of its outputs are valid), with the
        # monotonic time they came; None until PX4 sends one (the mock and PX4 both do).
        self.estimator_flags: tuple[float, int] | None = None
        # GPS_GLOBAL_ORIGIN as PX4 reports it: (lat deg, lon deg, alt m), None until it does.
        self.ekf_origin: tuple[float, float, float] | None = None
        # STATUSTEXT for the ground station (app/ground_notices.py), sent from a thread of
        # its own: MAVSDK's call blocks, the loop must not.
        self._status_out: queue.Queue[tuple[int, str] | None] = queue.Queue(maxsize=32)
        self._status_thread: threading.Thread | None = None

    # -- connection -------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> bool:
        """Blocking: open the connection and wait for the autopilot (run it in a thread)."""
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.action.action import Action
        from mavsdk.plugins.offboard.offboard import AttitudeRate, Offboard
        from mavsdk.plugins.param.param import Param
        from mavsdk.plugins.telemetry.telemetry import Telemetry

        self._AttitudeRate = AttitudeRate
        config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        self._mavsdk = Mavsdk(config)
        result = self._mavsdk.add_any_connection(self.url)
        if int(result) != 0:
            raise ConnectionError(f"MAVSDK could not open {self.url}: {result}")
        system = self._mavsdk.first_autopilot(timeout_s)
        if system is None:
            return False
        self._system = system
        self.telemetry = Telemetry(system)
        self.action = Action(system)
        self.offboard = Offboard(system)
        self.param = Param(system)
        direct = self._subscribe_direct(system)
        self._subscribe(odometry_from_telemetry=not direct)
        self._start_status_sender(system)
        self._connected = True
        return True

    def _start_status_sender(self, system: object) -> None:
        from mavsdk.plugins.server_utility.server_utility import ServerUtility, StatusTextType

        utility = ServerUtility(system)

        def run() -> None:
            while (item := self._status_out.get()) is not None:
                severity, text = item
                try:
                    # MAVSDK numbers its StatusTextType from DEBUG = 0 up; MAV_SEVERITY from
                    # EMERGENCY = 0 down.
                    utility.send_status_text(StatusTextType(7 - severity), text)
                except Exception as exc:
                    log.warning("event=statustext_failed text=%r error=%s", text, exc)

        self._status_thread = threading.Thread(target=run, name="statustext", daemon=True)
        self._status_thread.start()

    def send_status_text(self, severity: int, text: str) -> None:
        """A STATUSTEXT (MAV_SEVERITY ``severity``) to the ground station via PX4; never
        blocks (a full queue drops it: the notices are rate-limited, so it is stuck)."""
        if self._status_thread is None:
            return
        with contextlib.suppress(queue.Full):
            self._status_out.put_nowait((severity, text))

    def _on_odometry(self, odo: Odometry | None) -> None:
        if odo is None:
            return
        self.odometry = odo  # one reference assignment: atomic for the reader
        self.odometry_count += 1
        wake = self._wake
        if wake is not None:
            wake()

    def _subscribe(self, odometry_from_telemetry: bool) -> None:
        tel = self.telemetry

        def on_odometry(sample: object, _ud: object) -> None:
            self._on_odometry(odometry_from_mavsdk(sample, time.monotonic()))

        def on_mode(mode: object, _ud: object) -> None:
            self._flight_mode = getattr(mode, "name", str(mode))

        def on_armed(armed: bool, _ud: object) -> None:
            self._armed = bool(armed)

        def on_landed(state: object, _ud: object) -> None:
            self._landed = getattr(state, "name", str(state))

        def on_health(ok: bool, _ud: object) -> None:
            self._health_ok = bool(ok)

        def on_health_detail(health: object, _ud: object) -> None:
            self._armable = bool(health.is_armable)
            self._local_position_ok = bool(health.is_local_position_ok)

        def on_status_text(text: object, _ud: object) -> None:
            severity = getattr(text.type, "name", str(text.type))
            self.status_texts.append((time.monotonic(), severity, str(text.text)))
            self.status_text_count += 1
            log.info("event=px4_statustext severity=%s text=%r", severity, text.text)

        def on_connected(connected: bool, _ud: object) -> None:
            self._connected = bool(connected)
            log.warning("event=px4_link connected=%s", connected)

        if odometry_from_telemetry:
            tel.subscribe_odometry(on_odometry)
        tel.subscribe_flight_mode(on_mode)
        tel.subscribe_armed(on_armed)
        tel.subscribe_landed_state(on_landed)
        tel.subscribe_health_all_ok(on_health)
        tel.subscribe_health(on_health_detail)
        tel.subscribe_status_text(on_status_text)
        self._system.subscribe_is_connected(on_connected)

    def _subscribe_direct(self, system: object) -> bool:
        """ODOMETRY and ATTITUDE_TARGET as PX4 sent them, through MAVSDK's mavlink_direct
        plugin; False without the plugin (an older MAVSDK), when odometry comes from
        MAVSDK's telemetry and the hover throttle is learnt after the hand-over only.

        Why not telemetry's odometry: MAVSDK 4.1's subscription leaks 192 bytes of native
        memory a sample (measured: 0.98 MB a minute at PX4's 85 Hz, 1.4 GB a day; its
        mavlink_direct ODOMETRY, 2 bytes), which ``companion bench soak`` showed as the
        app's memory growing without bound. ODOMETRY's raw fields also carry its
        ``reset_counter``, which telemetry leaves out."""
        try:
            from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect

            self._direct = MavlinkDirect(system)
        except Exception as exc:  # an older MAVSDK: the feature is optional
            log.warning(
                "event=mavlink_direct unavailable reason=%r: odometry from telemetry (it leaks "
                "memory), hover throttle learnt after the hand-over only",
                str(exc),
            )
            return False

        def on_target(message: object, _ud: object) -> None:
            self.px4_thrust = px4_thrust_from_json(message.fields_json, time.monotonic())

        def on_odometry(message: object, _ud: object) -> None:
            self._on_odometry(odometry_from_mavlink_json(message.fields_json, time.monotonic()))

        def on_estimator(message: object, _ud: object) -> None:
            flags = estimator_flags_from_json(message.fields_json)
            if flags is not None:
                self.estimator_flags = (time.monotonic(), flags)

        def on_origin(message: object, _ud: object) -> None:
            self.ekf_origin = origin_from_json(message.fields_json)

        self._direct.subscribe_message("ATTITUDE_TARGET", on_target)
        self._direct.subscribe_message("ODOMETRY", on_odometry)
        self._direct.subscribe_message("ESTIMATOR_STATUS", on_estimator)
        self._direct.subscribe_message("GPS_GLOBAL_ORIGIN", on_origin)
        return True

    def set_wake(self, wake: Callable[[], None]) -> None:
        """``wake()`` is called on MAVSDK's thread right after each odometry sample."""
        self._wake = wake

    def status(self) -> Px4Status:
        return Px4Status(
            self._connected,
            self._flight_mode,
            self._armed,
            self._landed,
            self._health_ok,
            self._armable,
            self._local_position_ok,
        )

    # -- commands (blocking; call from a worker thread) --------------------------------------
    def request_rates(self, odometry_hz: float) -> None:
        self.telemetry.set_rate_odometry(odometry_hz)
        for name in ("set_rate_landed_state", "set_rate_attitude_quaternion"):
            try:
                getattr(self.telemetry, name)(10.0)
            except Exception as exc:  # optional streams; PX4 may refuse some
                log.info("event=rate_request_refused stream=%s error=%s", name, exc)

    def read_param_float(self, name: str) -> float | None:
        """One of PX4's float parameters (blocking), or None if PX4 did not give it."""
        try:
            return float(self.param.get_param_float(name))
        except Exception as exc:
            log.info("event=param_unavailable name=%s error=%s", name, exc)
            return None

    def read_param_int(self, name: str) -> int | None:
        """One of PX4's integer parameters (blocking), or None if PX4 did not give it."""
        try:
            return int(self.param.get_param_int(name))
        except Exception as exc:
            log.info("event=param_unavailable name=%s error=%s", name, exc)
            return None

    # -- external odometry (odometry/forwarder.py) -------------------------------------------
    def send_vision_odometry(self, vision: VisionOdometry) -> None:
        """One external odometry sample to PX4's EKF2: MAVLink ODOMETRY, frame LOCAL_NED,
        child BODY_FRD, estimator type VISION, stamped by PX4 on arrival; sent through
        MAVSDK's mavlink_direct. Not MAVSDK's mocap plugin: of its two frames, MOCAP_NED
        reaches EKF2 without a position and LOCAL_FRD never passes PX4's heading preflight
        check ("heading estimate not stable"; both measured on PX4 SITL, docs/px4.md)."""
        from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkMessage

        message = MavlinkMessage(
            message_name="ODOMETRY", target_system_id=0, target_component_id=0,
            fields_json=odometry_json(vision),
        )  # fmt: skip
        self._direct.send_message(message)

    def set_ekf_origin(self, latitude_deg: float, longitude_deg: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN at altitude 0 (blocking); PX4 answers GPS_GLOBAL_ORIGIN."""
        from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkMessage

        target = int(self._system.get_system_id())
        fields = {
            "target_system": target, "latitude": round(latitude_deg * 1e7),
            "longitude": round(longitude_deg * 1e7), "altitude": 0, "time_usec": 0,
        }  # fmt: skip
        message = MavlinkMessage(
            message_name="SET_GPS_GLOBAL_ORIGIN", target_system_id=target,
            target_component_id=1, fields_json=json.dumps(fields),
        )  # fmt: skip
        self._direct.send_message(message)

    def autopilot_identity(self, timeout_s: float) -> AutopilotIdentity:
        """AUTOPILOT_VERSION's USB ids and SYS_HITL (blocking; MAVSDK asks for the version
        at connection, so it may take a moment to arrive)."""
        from mavsdk.plugins.info.info import Info

        info = Info(self._system)
        vendor = product = None
        deadline = time.monotonic() + timeout_s
        while vendor is None and time.monotonic() < deadline:
            try:
                found = info.get_product()
                vendor, product = int(found.vendor_id), int(found.product_id)
            except Exception:  # not received yet
                time.sleep(0.2)
        hitl = None
        try:
            hitl = int(self.param.get_param_int("SYS_HITL"))
        except Exception as exc:
            log.info("event=param_unavailable name=SYS_HITL error=%s", exc)
        return AutopilotIdentity(vendor, product, hitl)

    def arm(self) -> None:
        self.action.arm()

    def take_off(self, altitude_m: float) -> None:
        self.action.set_takeoff_altitude(altitude_m)
        self.action.takeoff()

    def start_offboard(self) -> None:
        self.offboard.start()

    def hold(self) -> None:
        """Offboard stop (PX4 goes to Hold); then an explicit Hold in case it was not in it."""
        try:
            self.offboard.stop()
        finally:
            self.action.hold()

    # -- the setpoint (called every tick) ---------------------------------------------------
    def send_rates_thrust(self, rates_frd_rad_s: np.ndarray, throttle: float) -> None:
        deg = 180.0 / math.pi
        r, p, y = rates_frd_rad_s.tolist()
        self.offboard.set_attitude_rate(self._AttitudeRate(r * deg, p * deg, y * deg, throttle))

    def close(self) -> None:
        if self._status_thread is not None:
            with contextlib.suppress(queue.Full):
                self._status_out.put_nowait(None)
            self._status_thread.join(1.0)
            self._status_thread = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
