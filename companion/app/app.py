"""The asyncio orchestrator: the one place that owns the control loop, the offboard state
machine, the watchdogs and the shutdown path.

Per tick, data flows one way: latest odometry -> VehicleState -> reference -> controller
u_ref -> safety filter (latest obstacle set) -> u_safe -> thrust integration and
normalisation -> AttitudeRate setpoint.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import threading
import time

import numpy as np

from ..config import CoreParams, is_simulator
from ..core.actuation_delay import CommandsInFlight
from ..core.controller import reference_control
from ..core.disturbance import HorizontalDisturbance
from ..core.filter import COLLISION, SafetyFilter
from ..core.frames import yaw_of
from ..core.model import VehicleState
from ..core.standby import standby_setpoint
from ..core.thrust import ThrustInterface
from ..edges.flight_log import FlightLog, open_flight_log
from ..edges.operator import OperatorChannel
from ..edges.px4 import Px4Link
from ..edges.service import ServiceNotifier
from ..mapping.transform import stamp_order
from . import state_machine as sm
from .drills import run_tick_drills
from .engage import EngageSettings
from .engage_runner import EngageRunner
from .estimate_check import MAX_TRANSLATION_ONLY_TURN_RAD
from .faults import EXCEPTION_QUIET_TICKS, FaultKind, FaultLatch, Health
from .ground_notices import GroundNotices
from .loop import LoopStats, OdometryWake, collect_after_tick, realtime_loop, run_ticks
from .obstacle_source import ObstacleSource
from .odometry_timing import OdometryTracker, TrackedState
from .realtime import SWEEP_TICKS, blocking_executor, sweep_new_threads
from .reference import VelocityReference
from .setpoint_guard import guard_setpoint
from .simulation import reports_simulation
from .teleop_input import TeleopInput, stick_mapping

log = logging.getLogger("companion.app")

SIMULATION_CHECK_TIMEOUT_S = 5.0  # for PX4's AUTOPILOT_VERSION, asked at connection

COMMANDING = (
    sm.State.STREAMING,
    sm.State.ENGAGING,
    sm.State.FLYING,
    sm.State.YIELDED,
    sm.State.HOLDING,
    sm.State.ENGAGE_FAILED,
)


def _odometry_problem(odo, tracked: TrackedState) -> str:
    """Why the odometry is not usable, in the fault's words."""
    if odo is not None and not odo.finite():
        return "odometry not finite (NaN or inf in position, velocity or attitude)"
    if tracked.implausible is not None:
        return f"{tracked.implausible} (none plausible for {tracked.sample_age_s:.3f} s)"
    return f"odometry stale ({tracked.sample_age_s:.3f} s old)"


class CompanionApp:
    def __init__(
        self,
        params: CoreParams,
        link: Px4Link | None = None,
        notifier: ServiceNotifier | None = None,
    ) -> None:
        self.params = params
        self.notifier = notifier or ServiceNotifier()
        self._last_status_s = -math.inf
        s = params.settings
        self.settings = s
        self.link = link or Px4Link(s.px4.connection_url)
        self.mode = sm.EngageMode(s.px4.engage)
        self.state = sm.State.CONNECTING
        self.filter = SafetyFilter(params.cbf, params.filter)
        self.thrust = ThrustInterface(
            params.cbf.mass,
            params.cbf.g,
            s.px4.hover_throttle,
            s.px4.thrust_estimate_time_constant_s,
            4.0 if s.px4.adapt_hover_throttle else None,
        )
        self.reference = VelocityReference(
            s.operator.max_speed_m_s,
            max_accel_m_s2=s.teleop.max_accel_m_s2,
            max_jerk_m_s3=s.teleop.max_jerk_m_s3,
            max_descent_m_s=s.operator.max_descent_m_s,
            max_yaw_rate_rad_s=s.operator.max_yaw_rate_rad_s,
        )
        self.obstacles = ObstacleSource(
            s.obstacles.static_points_ned,
            s.obstacles.estimate_sigmas,
            s.obstacles.max_estimate_margin_m,
        )
        self.operator = OperatorChannel(
            self.status,
            s.operator.allow_fault_injection,
            self.loop_stats,
            allow_engage=is_simulator(s),
            allow_steer=is_simulator(s),
        )
        self.teleop = TeleopInput(
            s.teleop.source, s.teleop.timeout_s, self.operator, mapping=stick_mapping(s)
        )
        self.flight_log: FlightLog | None = None
        self.notices = GroundNotices(self._send_status_text)
        # How blocking PX4 commands run: in a worker thread; the fast simulation, whose link
        # answers at once, runs them inline so that simulated time stays deterministic.
        self.blocking = asyncio.to_thread
        self.filter_enabled = s.filter.enabled
        if not self.filter_enabled:
            log.warning("event=filter_disabled reason=config (simulation only): u_ref is sent")
        self._last_obstacle_log = -math.inf
        self.stats = LoopStats()
        self.period_s = params.control_period_s
        self.stop_event = asyncio.Event()
        self.faults = FaultLatch()
        self._ticks_since_exception = EXCEPTION_QUIET_TICKS
        self.engage_failure: str | None = None
        self.engage = EngageRunner(
            self.link,
            EngageSettings(
                timeout_s=s.px4.engage_timeout_s,
                confirm_timeout_s=s.px4.engage_confirm_timeout_s,
                max_backoff_s=s.px4.engage_max_backoff_s,
            ),
            s.px4.takeoff_altitude_m,
            lambda fn, *args: self.blocking(fn, *args),
        )
        self.odometry = OdometryTracker(
            s.px4.odometry_timeout_s, 1.0 / s.px4.odometry_rate_hz, params.cbf.mass, params.cbf.g
        )
        self.disturbance = HorizontalDisturbance()
        self.in_flight = CommandsInFlight(s.px4.actuation_lag_s, s.px4.rate_lag_s)
        self._last_command_s: float | None = None
        self._az_filtered = 0.0
        self._wake: OdometryWake | None = None
        self.last_tracked: TrackedState | None = None
        self.streaming_since: float | None = None
        self.last_tick_end = time.monotonic()
        self.watchdog_tripped = threading.Event()
        self.last_result = None
        self.last_velocity: np.ndarray | None = None
        self.last_velocity_time: float | None = None
        self.exit_code = 0
        self._stop_watchdog = False
        self.perception = None
        self.perception_stale = False
        self._last_pose_stamp: float | None = None
        self._offboard_seen_off = False
        self._offboard_left_since_stop = False

    @property
    def fault(self) -> str | None:
        """The latched fault's reason (faults.py), if any."""
        return self.faults.reason

    # -- status -----------------------------------------------------------------------------
    def status(self) -> dict:
        r = self.last_result
        sub = self.teleop.subscriber
        px4 = self.link.status() if self.state != sm.State.CONNECTING else None
        log_path = None if self.flight_log is None else self.flight_log.path
        return {
            "state": self.state.value,
            "mode": self.mode.value,
            "fault": self.fault,
            "engage_failed": self.engage_failure,
            "odometry_gaps": self.odometry.stats.gaps,
            "odometry_longest_gap_s": self.odometry.stats.longest_s,
            "predicted_ticks": self.odometry.stats.predicted_ticks,
            "px4_mode": px4.flight_mode if px4 else None,
            "ticks": self.stats.ticks,
            "overruns": self.stats.overruns,
            "hover_throttle": self.thrust.hover_throttle,
            "climbing": self.reference.climbing,
            # The estimate flown on (PX4's odometry, made consistent), and the ground it
            # took off from: what "the altitude asked" is measured against.
            "position_ned": None
            if self.last_tracked is None
            else self.last_tracked.position_ned.tolist(),
            "takeoff_ground_z_ned": self.engage.ground_z_ned,
            "h1": None if r is None else r.h1,
            "nu0_min": None if r is None else r.nu0_min,
            "filter_active": None if r is None else list(r.active),
            "perception_stale": self.perception_stale,
            "obstacles": self.obstacles.latest().count,
            # Kept beyond eps from static points for the estimate's error (obstacle_source.py).
            "eps_margin_m": self.obstacles.margin_m,
            # Sets perception mapped before an estimator reset it had not yet followed.
            "obstacle_sets_refused": self.obstacles.refused_old_frame,
            "clouds": None if self.perception is None else self.perception.clouds,
            "teleop": self.teleop.reason,
            "teleop_received": None if sub is None else sub.received,
            "teleop_rejected": None if sub is None else sub.rejected,
            "teleop_foreign": None if sub is None else sub.foreign,
            "statustexts": [text for _, _, text in self.notices.sent],
            "flight_log": None if log_path is None else str(log_path),
            "flight_log_problem": None if self.flight_log is None else self.flight_log.problem,
        }

    def loop_stats(self, reset: bool) -> dict:
        """Compute time, lateness and CPU share since the last reset (for bench loop)."""
        now, cpu = time.monotonic(), time.process_time()
        if reset or not hasattr(self, "_stats_window"):
            self._stats_window = (now, cpu)
            self.stats.compute_s.clear()
            self.stats.lateness_s.clear()
            self.stats.to_send_s.clear()
            self.stats.overruns = 0
            self.stats.skipped = 0
            self.stats.late_ticks.clear()
            return {"reset": True}
        t0, c0 = self._stats_window
        compute = np.array(self.stats.compute_s) * 1e6
        late = np.array(self.stats.lateness_s) * 1e6
        to_send = np.array(self.stats.to_send_s) * 1e6

        def pct(a: np.ndarray, q: float) -> float | None:
            return float(np.percentile(a, q)) if a.size else None

        return {
            "ticks": int(compute.size),
            "wall_s": now - t0,
            "cpu_share": (cpu - c0) / max(now - t0, 1e-9),
            "compute_us": {"p50": pct(compute, 50), "p99": pct(compute, 99)},
            "to_send_us": {"p50": pct(to_send, 50), "p99": pct(to_send, 99)},
            "lateness_us": {"p50": pct(late, 50), "p99": pct(late, 99), "max": pct(late, 100)},
            "overruns": self.stats.overruns,
            "skipped": self.stats.skipped,
            "late_ticks": self.stats.late_ticks[-50:],
        }

    # -- lifecycle --------------------------------------------------------------------------
    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        loop.set_default_executor(blocking_executor())  # asyncio.to_thread's threads
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._on_signal, sig)
        transport = None
        op = self.settings.operator
        if op.port:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: self.operator, local_addr=(op.bind_address, op.port)
            )
        self.open_edges()
        tasks = [loop.create_task(self._feed_watchdog_until_the_loop_runs())]
        if self.teleop.joystick is not None:
            tasks.append(loop.create_task(self.teleop.joystick.run(self.stop_event)))
        try:
            await self._connect()
            if self.settings.perception.enabled and not self.stop_event.is_set():
                self._start_perception()
            if not self.stop_event.is_set():
                self._start_watchdog()
                await self._control_loop()
        finally:
            await self._shutdown()
            for task in tasks:
                task.cancel()
            if transport is not None:
                transport.close()
        return self.exit_code

    async def _feed_watchdog_until_the_loop_runs(self) -> None:
        """Waiting for PX4 is not a hang: ping from the event loop until the control loop
        takes the watchdog over (from then on only finished ticks ping)."""
        while self.stats.ticks == 0 and not self.stop_event.is_set():
            self.notifier.watchdog(time.monotonic())
            self._update_service_status(time.monotonic(), force=True)
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self.stop_event.wait(), 0.2)

    def service_status(self) -> str:
        """One line for ``systemctl status``: what the app is doing, and what is wrong."""
        st = sm.State
        state = self.state
        px4 = self.settings.px4
        if state == st.CONNECTING:
            text = f"waiting for PX4 at {px4.connection_url}"
        elif state == st.WAITING_ODOMETRY:
            text = "PX4 connected; waiting for healthy odometry"
        elif state == st.STREAMING:
            text = f"streaming setpoints; waiting for the {self.mode.value} to engage"
        elif state == st.ENGAGING:
            text = "engaging Offboard"
        elif state == st.FLYING:
            r = self.last_result
            active = r is not None and bool(r.active)
            text = f"armed, in Offboard; filter {'active' if active else 'idle'}"
        elif state == st.ENGAGE_FAILED:
            text = f"engage_failed: {self.engage_failure}; an explicit engage retries"
        elif state == st.YIELDED:
            text = "yielded: PX4 flies (left Offboard or not engaged since start)"
        else:
            text = f"holding: {self.fault or 'Hold commanded'}"
        if self.perception is not None:
            if self.perception.failed:
                text += "; perception FAILED (its process kept dying): braking to a hover"
            elif self.perception.clouds == 0:
                text += "; perception: waiting for the first cloud"
            elif self.perception_stale:
                text += "; perception STALE: braking to a hover"
        if self.fault and state != st.HOLDING:
            text += f"; fault: {self.fault}"
        log_problem = None if self.flight_log is None else self.flight_log.problem
        if log_problem:
            text += f"; flight log: {log_problem}"
        return text

    def _update_service_status(self, now: float, force: bool = False) -> None:
        if not self.notifier.enabled or (not force and now - self._last_status_s < 0.5):
            return
        self._last_status_s = now
        self.notifier.status(self.service_status())
        perception_up = self.perception is None or self.perception.clouds > 0
        if self.state != sm.State.CONNECTING and perception_up:
            self.notifier.ready()  # once: PX4 connected and perception up

    def open_edges(self) -> None:
        """The teleop source and the flight log; the loop only ever polls them."""
        s = self.settings
        if s.teleop.source == "zenoh":
            from ..teleop.zenoh_link import TeleopSubscriber

            z = s.teleop.zenoh
            self.teleop.subscriber = TeleopSubscriber(
                z.mode, z.listen, z.connect, z.key, z.config_file
            )
            log.info("event=teleop_source source=zenoh key=%s", z.key)
        elif s.teleop.source == "joystick":
            from ..teleop.joystick import Joystick

            self.teleop.joystick = Joystick(s.teleop.joystick.device)
            log.info("event=teleop_source source=joystick device=%r", s.teleop.joystick.device)
        if s.flight_log.directory or s.foxglove_live.enabled:
            self.flight_log = open_flight_log(s)
            self.flight_log.event(time.monotonic(), "start", config_mode=self.mode.value)

    def _on_signal(self, sig: signal.Signals) -> None:
        log.warning("event=signal signal=%s state=%s", sig.name, self.state.value)
        self.stop_event.set()
        if self._wake is not None:
            self._wake()  # the loop may be waiting for odometry

    async def _connect(self) -> None:
        px4 = self.settings.px4
        log.info("event=connecting url=%s", px4.connection_url)
        while not self.stop_event.is_set():
            try:
                ok = await asyncio.to_thread(self.link.connect, px4.connect_timeout_s)
            except ConnectionError as exc:  # e.g. the port is taken, the serial device absent
                log.error("event=px4_connection_failed error=%r retrying in 1 s", str(exc))
                self.link.close()
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self.stop_event.wait(), 1.0)
                continue
            if ok:
                break
            log.warning("event=px4_not_found url=%s retrying", px4.connection_url)
        if self.stop_event.is_set():
            return
        if px4.simulation and not await self._px4_agrees_it_is_a_simulator():
            return
        await asyncio.to_thread(self.link.request_rates, px4.odometry_rate_hz)
        log.info("event=connected odometry_rate_hz=%g", px4.odometry_rate_hz)
        if px4.hover_throttle_from_px4:
            await self._hover_throttle_from_px4()
        self.state = sm.State.WAITING_ODOMETRY

    async def _px4_agrees_it_is_a_simulator(self) -> bool:
        """The config says simulator: PX4 must say so too (app/simulation.py), or the app
        refuses to fly (exit 2: systemd does not restart a refusal)."""
        identity = await asyncio.to_thread(self.link.autopilot_identity, SIMULATION_CHECK_TIMEOUT_S)
        simulated, reported = reports_simulation(identity)
        if simulated:
            log.info("event=simulator_confirmed px4_reports=%r", reported)
            return True
        why = (
            f"px4.simulation is true but PX4 reports {reported}: refusing the simulator-only "
            "features (auto engage, the filter bypass, fault drills, engage and steering over "
            "the operator channel); set px4.simulation: false for a vehicle"
        )
        log.error("event=refusing_to_fly reason=%r", why)
        self.notifier.status(f"refusing to fly: {why}")
        self.exit_code = 2
        self.stop_event.set()
        return False

    async def _hover_throttle_from_px4(self) -> None:
        """Start the hover-throttle model from PX4's own MPC_THR_HOVER (what PX4's position
        controller hovers with); the adaptation refines it in flight."""
        value = await asyncio.to_thread(self.link.read_param_float, "MPC_THR_HOVER")
        lo, hi = self.thrust.bounds
        if value is not None and lo <= value <= hi:
            log.info("event=hover_throttle source=MPC_THR_HOVER value=%.3f", value)
            self.thrust.hover_throttle = value
        else:
            log.warning(
                "event=hover_throttle source=config value=%.3f px4=%s",
                self.thrust.hover_throttle,
                value,
            )

    async def _shutdown(self) -> None:
        self.notifier.stopping(self.fault or "asked to stop")
        if self.state in (sm.State.FLYING, sm.State.ENGAGING):
            log.warning("event=hold reason=shutdown")
            with contextlib.suppress(Exception):
                await asyncio.wait_for(asyncio.to_thread(self.link.hold), 3.0)
        self._stop_watchdog = True
        self._log_loop_summary()
        if self.perception is not None:
            self.perception.stop()
        if self.teleop.subscriber is not None:
            self.teleop.subscriber.close()
        if self.flight_log is not None:
            self.flight_log.event(time.monotonic(), "stop", fault=self.fault)
            self.flight_log.close()
        self.link.close()

    def _log_loop_summary(self) -> None:
        if not self.stats.compute_s:
            return
        compute = np.array(self.stats.compute_s) * 1e6
        late = np.array(self.stats.lateness_s) * 1e6
        log.info(
            "event=loop_summary ticks=%d overruns=%d skipped=%d compute_us_p50=%.0f "
            "compute_us_p99=%.0f lateness_us_p50=%.0f lateness_us_p99=%.0f",
            self.stats.ticks,
            self.stats.overruns,
            self.stats.skipped,
            np.median(compute),
            np.percentile(compute, 99),
            np.median(late),
            np.percentile(late, 99),
        )

    def _start_perception(self) -> None:
        """The Zenoh/map child process (see edges/perception_process.py for why a process)."""
        from ..edges.cloud_keys import cloud_keys
        from ..edges.perception_process import PerceptionProcess, PerceptionSettings

        pc = self.settings.perception
        self.perception = PerceptionProcess(
            PerceptionSettings(
                zenoh_mode=pc.zenoh_mode,
                listen=list(pc.listen),
                connect=list(pc.connect),
                keys=cloud_keys(pc.key, pc.ros2_topic, pc.ros2_domain),
                R_body_sensor=[list(row) for row in pc.sensor_rotation_body],
                t_body_sensor_m=list(pc.sensor_translation_body_m),
                min_range_m=pc.min_range_m,
                max_range_m=pc.max_range_m,
                min_usable_share=pc.min_usable_share,
                self_box_min_m=tuple(pc.self_box_min_m),
                self_box_max_m=tuple(pc.self_box_max_m),
                voxel_m=pc.voxel_m,
                window_m=pc.window_m,
                obstacle_count=pc.obstacle_count,
                cpu_policy=pc.cpu_policy,
                blind_cone_half_fov_deg=pc.blind_cone_half_fov_deg,
                direction_bin_deg=pc.direction_bin_deg,
                obstacles_per_direction=pc.obstacles_per_direction,
                log_clouds=self.flight_log is not None,
                zenoh_config_file=pc.zenoh_config_file,
            ),
            self.obstacles.publish,
            self.log_cloud,
        )
        self.perception.start()
        log.info(
            "event=perception_started keys=%s listen=%s connect=%s",
            cloud_keys(pc.key, pc.ros2_topic, pc.ros2_domain), pc.listen, pc.connect,
        )  # fmt: skip

    def _perception_fresh(self, now: float) -> bool:
        if self.perception is None:
            return True
        age = now - self.obstacles.latest().stamp_s
        fresh = age <= self.settings.perception.stale_timeout_s
        if fresh == self.perception_stale:  # a change: say so once
            self.perception_stale = not fresh
            if fresh:
                log.warning("event=perception_back")
            elif self.perception.clouds == 0:  # never there: its "age" would be the uptime
                log.warning("event=perception_waiting reason='no cloud yet' action=brake_to_hover")
            else:
                log.warning("event=perception_stale age_s=%.2f action=brake_to_hover", age)
            if self.state == sm.State.FLYING or fresh:
                self.notices.perception(now, not fresh, age if self.perception.clouds else None)
        return fresh

    # -- watchdog (a thread: it must work when the event loop itself is stuck) --------------
    def _start_watchdog(self) -> None:
        self._stop_watchdog = False
        limit = self.settings.loop.stall_timeout_s

        def watch() -> None:
            while not self._stop_watchdog:
                time.sleep(limit / 4)
                stalled = time.monotonic() - self.last_tick_end
                airborne = self.state in (sm.State.FLYING, sm.State.ENGAGING)
                if stalled > limit and airborne and not self.watchdog_tripped.is_set():
                    self.watchdog_tripped.set()
                    log.error("event=hold reason=loop_stalled stalled_s=%.3f", stalled)
                    try:
                        self.link.hold()
                    except Exception as exc:
                        log.error("event=hold_failed error=%s", exc)

        threading.Thread(target=watch, name="loop-watchdog", daemon=True).start()

    # -- the loop ---------------------------------------------------------------------------
    async def _control_loop(self) -> None:
        lp = self.settings.loop
        wake = None
        if lp.timing == "odometry":
            wake = OdometryWake(asyncio.get_running_loop())
            self.link.set_wake(wake)
            self._wake = wake
        with realtime_loop(lp.realtime_priority):
            await run_ticks(
                self._guarded_tick,
                lambda: None if self.link.odometry is None else self.link.odometry.received_s,
                self._tick_ended,
                self.stop_event,
                wake,
                self.period_s,
                lp.phase_lock_offset_s,
            )

    def _guarded_tick(self, now: float) -> None:
        try:
            self.tick(now)
            self._ticks_since_exception += 1
        except Exception as exc:
            log.exception("event=tick_exception")
            self._ticks_since_exception = 0
            self._raise_fault(FaultKind.EXCEPTION, f"exception in tick: {exc!r}")

    def _tick_ended(self, now: float, latency_s: float, compute_s: float, by_sample: bool) -> None:
        end = now + compute_s
        self.last_tick_end = end
        self.notifier.watchdog(end)  # only a finished tick feeds systemd's watchdog
        self._update_service_status(end)
        if self.stats.record(now, latency_s, compute_s, self.period_s * 1.5):
            limit = self.settings.loop.max_consecutive_overruns
            if self.stats.consecutive_overruns >= limit:
                overran = self.stats.consecutive_overruns
                self._raise_fault(FaultKind.OVERRUN, f"loop overran {overran} ticks in a row")
        collect_after_tick(self.stats.ticks)
        if self.stats.ticks % SWEEP_TICKS == 0:
            sweep_new_threads(self.settings.loop.realtime_priority)

    def _raise_fault(self, kind: FaultKind, reason: str) -> None:
        if self.faults.raise_fault(kind, reason):
            log.error("event=fault reason=%r state=%s", reason, self.state.value)

    def tick(self, now: float) -> None:
        """One tick at ``now`` (monotonic s): inputs, state machine, the data flow, the
        setpoint. The loop calls it on each odometry sample; the fast simulation on
        simulated time."""
        run_tick_drills(self.operator)
        tracked = self.odometry.update(now, self.link.odometry, self.thrust.thrust_estimate_n)
        self.last_tracked = tracked
        if tracked.reset_jump_ned is not None:
            self._follow_estimator_reset(now, tracked.reset_jump_ned, tracked.reset_turn_rad)
        status = self.link.status()
        if self.state == sm.State.FLYING and not tracked.usable:
            self._raise_fault(FaultKind.ODOMETRY, _odometry_problem(self.link.odometry, tracked))
        elif self.state == sm.State.FLYING and tracked.sample_age_s > ODOMETRY_GAP_NOTICE_S:
            self.notices.odometry_gap(now, tracked.sample_age_s)
        if self.watchdog_tripped.is_set():
            self._raise_fault(FaultKind.STALL, "control loop stalled (watchdog)")
        if self.state == sm.State.ENGAGING:
            self.engage.update(now, status)
        streaming_s = 0.0 if self.streaming_since is None else now - self.streaming_since
        if status.connected and status.flight_mode != "OFFBOARD":
            self._offboard_seen_off = True
            self._offboard_left_since_stop = True
        inputs = sm.Inputs(
            connected=status.connected,
            odometry_fresh=tracked.usable,
            px4_offboard=status.flight_mode == "OFFBOARD",
            px4_armed=status.armed,
            px4_in_air=status.landed_state == "IN_AIR",
            streaming_s=streaming_s,
            engage_requested=self._joystick_engage(),
            fault=self.fault,
            engage_done=self.engage.done,
            engage_failed=self.engage.failed,
            offboard_seen_off=self._offboard_seen_off,
            fault_cause_present=self.faults.cause_present(
                Health(
                    tracked.usable,
                    self.stats.consecutive_overruns,
                    self._ticks_since_exception,
                )
            ),
            offboard_left_since_stop=self._offboard_left_since_stop,
        )
        result = sm.step(self.state, self.mode, inputs)
        if result.consumed_engage:
            self.operator.take_engage()
            if result.state == self.state:
                log.warning("event=engage_refused reason=%r", result.reason)
        if result.state != self.state:
            self._change_state(now, result, tracked)
        self._act(now, result.action, status, tracked)
        if self.state in COMMANDING and tracked.usable:
            self._command(now, tracked)
            if self.streaming_since is None:
                self.streaming_since = now
        else:
            self.streaming_since = None

    def _follow_estimator_reset(self, now: float, jump_ned: np.ndarray, turn_rad: float) -> None:
        """PX4's EKF moved its estimate (estimate_check.py): the hold and the LiDAR map move
        with it, the configuration's static points stay (obstacle_source.py). A reset that
        also turned the frame cannot be followed by a translation: the map is dropped
        (perception is stale, so the vehicle brakes, until a new scan is mapped)."""
        self.reference.shift(jump_ned)
        self._last_pose_stamp = None
        translated = turn_rad <= MAX_TRANSLATION_ONLY_TURN_RAD
        obstacles = self.obstacles.follow_reset(jump_ned if translated else None)
        if self.perception is not None:
            self.perception.reset_map(jump_ned if translated else None)
        if not translated and self.perception is not None:
            log.warning(
                "event=map_dropped reason='the estimator reset turned the frame %.1f deg'",
                math.degrees(turn_rad),
            )
        if self.flight_log is not None:
            self.flight_log.event(
                now, "estimator_reset", jump_ned_m=jump_ned.tolist(),
                turn_deg=math.degrees(turn_rad), obstacles=obstacles,
                map=None if self.perception is None else "moved" if translated else "dropped",
            )  # fmt: skip

    def _change_state(self, now: float, result: sm.Step, tracked: TrackedState) -> None:
        old, new = self.state, result.state
        log.warning("event=state old=%s new=%s reason=%r", old.value, new.value, result.reason)
        if new == sm.State.ENGAGE_FAILED:
            log.error("event=engage_failed reason=%r", result.reason)
            self.engage_failure = result.reason
        if tracked.usable:
            # Every change of who flies starts from holding where the vehicle is; an auto
            # engage climbs on from where PX4's takeoff ended to the altitude asked.
            goal = None
            ground = self.engage.ground_z_ned
            if new == sm.State.FLYING and old == sm.State.ENGAGING and ground is not None:
                goal = ground - self.settings.px4.takeoff_altitude_m
            self.reference.reset(tracked.position_ned, yaw_of(tracked.R_body_to_ned), goal)
        if new in (sm.State.ENGAGING, sm.State.FLYING) and old != sm.State.ENGAGING:
            self.faults.clear(by=result.reason)  # an explicit engage, the cause gone
            self.engage_failure = None
            self.watchdog_tripped.clear()
        if new in (sm.State.YIELDED, sm.State.HOLDING, sm.State.ENGAGE_FAILED):
            self._offboard_left_since_stop = False
        if new != sm.State.ENGAGING:
            self.engage.cancel()
        if new == sm.State.FLYING:
            log.info(
                "event=hover_throttle source=handover value=%.3f learnt_from_px4_s=%.1f",
                self.thrust.hover_throttle,
                self.thrust.px4_observed_s,
            )
        if self.flight_log is not None:
            self.flight_log.event(now, "state", old=old.value, new=new.value, reason=result.reason)
        self.notices.state_changed(now, new.value, result.reason, self.link.status().flight_mode)
        self.state = new

    def _act(self, now: float, action: sm.Action, status, tracked: TrackedState) -> None:
        if action == sm.Action.COMMAND_HOLD:
            log.warning("event=hold reason=%r", self.fault)
            self.notices.hold(now, self.fault)
            asyncio.get_running_loop().create_task(self._hold())
        elif action == sm.Action.BEGIN_ENGAGE:
            from_ground = self.mode == sm.EngageMode.AUTO
            self.engage.begin(now, status, from_ground, float(tracked.position_ned[2]))
            self.engage.update(now, status)

    async def _hold(self) -> None:
        try:
            await self.blocking(self.link.hold)
            log.info("event=px4_request name=hold result=ok")
        except Exception as exc:
            log.error("event=px4_request name=hold result=failed error=%s", exc)

    def _command(self, now: float, tracked: TrackedState) -> None:
        """One pass of the data flow, and the setpoint."""
        params = self.params
        dt = self._tick_dt(now)
        in_control = self.state == sm.State.FLYING
        R = tracked.R_body_to_ned
        if not in_control:
            # PX4 flies; our estimate follows what holding the attitude would need.
            self.thrust.reset(params.cbf.mass * params.cbf.g / max(float(R[2, 2]), 0.5))
            self.disturbance.reset()
            if self.reference.anchor_ned is None or self.state != sm.State.YIELDED:
                self.reference.reset(tracked.position_ned, yaw_of(R), None)
            self.in_flight.clear()
            if tracked.new_sample:
                self._learn_px4_hover(tracked)
        now_state = VehicleState(
            tracked.position_ned, tracked.velocity_ned, R, self.thrust.thrust_estimate_n
        )
        # What this tick decides acts once the commands already in flight have.
        odo = self.link.odometry
        state = self.in_flight.predict(
            now_state, now, params.cbf.mass, params.cbf.g, self.disturbance.estimate_ned,
            None if odo is None else odo.rates_frd_rad_s,
        )  # fmt: skip
        # No fresh perception: ignore the operator and brake to a hover until clouds return.
        perception_ok = self._perception_fresh(now)
        command = self.teleop.command(now, yaw_of(R)) if in_control and perception_ok else None
        ref = self.reference.update(tracked.position_ned, command, dt)
        u_ref = reference_control(
            state, ref, params.controller, params.cbf.mass, params.cbf.g,
            self.disturbance.estimate_ned,
        ).u_ref  # fmt: skip
        # Right after a hand-over the hover throttle is still being learnt: the barrier
        # allows the thrust error that may remain (README, "a vehicle the app does not know").
        margin = self.thrust.acceleration_error_bound_m_s2(
            self.settings.px4.hover_throttle_uncertainty
        )
        eps_margin_m = self.obstacles.eps_margin_m(
            None if odo is None else odo.position_variance_ned_m2
        )
        result = self.filter.step(
            state, u_ref, self.obstacles.latest(), dt, margin, self.disturbance.estimate_ned,
            eps_margin_m,
        )  # fmt: skip
        self.last_result = result
        if result.active:
            self.stats.filter_active_ticks += 1
        u_sent = result.u_safe if self.filter_enabled else result.u_ref
        thrust_before_n = self.thrust.thrust_estimate_n
        thrust = self.thrust.command(float(u_sent[3]), dt)
        if thrust.saturated:  # what flies is the thrust rate the throttle could give
            u_sent = u_sent.copy()
            u_sent[3] = (self.thrust.thrust_estimate_n - thrust_before_n) / dt
        if in_control:
            rates_out, throttle_out = u_sent[:3], thrust.throttle
        else:  # PX4 may fly it before the app knows (core/standby.py): level and brake
            rates_out, throttle_out = standby_setpoint(
                tracked.velocity_ned, R, self.thrust.hover_throttle, params.cbf.g
            )
            u_sent = np.array([*rates_out, 0.0])
        rates, throttle, problem = guard_setpoint(
            rates_out, throttle_out, self.thrust.hover_throttle
        )
        if problem is not None:
            self._raise_fault(FaultKind.EXCEPTION, problem)
        self.link.send_rates_thrust(rates, throttle)
        self.stats.to_send_s.append(time.monotonic() - now)
        if in_control and self.filter_enabled:  # after the setpoint: a notice may search
            self.notices.filter_step(
                now, any(name.startswith(COLLISION) for name in result.active),
                float(np.linalg.norm(result.intervention)),
                lambda: self._braking_obstacle_offset(tracked.position_ned, result), yaw_of(R),
            )  # fmt: skip
        self.odometry.commanded(u_sent)
        if in_control:
            self.in_flight.sent(u_sent, now)
        if in_control and tracked.new_sample:  # after the setpoint: they act from the next tick
            self.disturbance.update(
                self.link.odometry.received_s, tracked.velocity_ned, R, now_state.thrust_n,
                params.cbf.mass, params.cbf.g,
            )  # fmt: skip
            self._adapt_hover(tracked, thrust.throttle)
        if self.flight_log is not None:
            self._log_tick(now, tracked, ref, command, result, throttle, dt)
        # After the setpoint is out: handing the pose over wakes a queue-feeder thread.
        if self.perception is not None and tracked.new_sample:
            stamp = odo.time_usec * 1e-6
            # The history's own rule: a clock that jumped back starts it again.
            if stamp_order(self._last_pose_stamp, stamp) != "stale":
                self._last_pose_stamp = stamp
                self.perception.add_pose(stamp, odo.position_ned, odo.R_body_to_ned)

    def _braking_obstacle_offset(self, position_ned: np.ndarray, result) -> np.ndarray | None:
        """The obstacle the filter brakes for, from the vehicle: the nearest point within
        45 deg of the most critical row's virtual obstacle (17) (the floor below is often
        nearer than the wall braked for)."""
        virtual = result.virtual_obstacle_ned
        points = self.obstacles.latest().points_ned
        if virtual is None or len(points) == 0:
            return None
        towards = virtual - position_ned
        norm = float(np.linalg.norm(towards))
        if norm < 1e-6:
            return None
        offsets = points - position_ned
        distances = np.sqrt(np.einsum("ij,ij->i", offsets, offsets))
        ahead = offsets @ (towards / norm) >= math.cos(math.radians(45.0)) * distances
        if not ahead.any():
            return towards
        candidates = np.flatnonzero(ahead)
        return offsets[candidates[int(np.argmin(distances[candidates]))]]

    def _send_status_text(self, severity: int, text: str) -> None:
        send = getattr(self.link, "send_status_text", None)
        if send is not None:
            send(severity, text)

    def _tick_dt(self, now: float) -> float:
        """The time this tick's command is held: since the last tick, within [0.5, 3] periods."""
        last, self._last_command_s = self._last_command_s, now
        if last is None:
            return self.period_s
        return min(max(now - last, 0.5 * self.period_s), 3.0 * self.period_s)

    def log_cloud(self, points_ned: np.ndarray, stamp_s: float) -> None:
        """A decimated scan (about once a second) for the flight log; from perception's side."""
        if self.flight_log is not None:
            t = time.monotonic()
            self.flight_log.put(
                "/cloud",
                t,
                {"t_s": t, "scan_stamp_s": stamp_s, "points_ned_m": np.array(points_ned)},
            )

    def _joystick_engage(self) -> bool:
        """The engage request: the local operator channel's, or the joystick button's."""
        if self.teleop.take_engage():
            log.info("event=engage_requested source=joystick")
            self.operator.engage_requested = True
        return self.operator.engage_requested

    def _log_tick(self, now: float, odo, ref, command, result, throttle: float, dt: float) -> None:
        """After the setpoint has left: one /control message, the obstacles now and then."""
        v_ref = np.zeros(3) if ref.velocity_ned is None else ref.velocity_ned
        velocity_error = odo.velocity_ned - v_ref
        virtual = result.virtual_obstacle_ned
        virtual = None if virtual is None else virtual.tolist()
        self.flight_log.put(
            "/control",
            now,
            {
                "t_s": now,
                "state": self.state.value,
                "predicted": odo.predicted,
                "odometry_age_s": odo.sample_age_s,
                "position_ned_m": odo.position_ned.tolist(),
                "velocity_ned_m_s": odo.velocity_ned.tolist(),
                "velocity_bias_ned_m_s": self.odometry.velocity.bias_ned.tolist(),
                "R_body_to_ned": odo.R_body_to_ned.ravel().tolist(),
                "reference_velocity_ned_m_s": (
                    [0.0, 0.0, 0.0] if ref.velocity_ned is None else ref.velocity_ned.tolist()
                ),
                "command_velocity_ned_m_s": (
                    None if command is None else command.velocity_ned.tolist()
                ),
                "u_ref": result.u_ref.tolist(),
                "u_safe": result.u_safe.tolist(),
                "throttle": throttle,  # as sent
                "thrust_estimate_n": self.thrust.thrust_estimate_n,
                "hover_throttle": self.thrust.hover_throttle,
                "disturbance_ned_m_s2": self.disturbance.estimate_ned.tolist(),
                "h1": result.h1,
                "h2": result.h2,
                "nu0_min": result.nu0_min,
                "eps_margin_m": self.obstacles.margin_m,
                "nu1_min": result.nu1_min,
                "nu2_min": result.nu2_min,
                "active": list(result.active),
                "relaxed": list(result.relaxed),
                "solver_status": result.solver_status,
                "compute_us": result.compute_time_s * 1e6,
                "qp_iterations": result.qp_iterations,
                "tick_dt_s": dt,
                "intervention": result.intervention.tolist(),
                "intervention_norm": float(np.linalg.norm(result.intervention)),
                "velocity_error_ned_m_s": velocity_error.tolist(),
                "tracking_error_m_s": float(np.linalg.norm(velocity_error)),
                "virtual_obstacle_ned_m": virtual,
                "n_obstacles": result.n_obstacles,
            },
        )
        rate = self.settings.flight_log.obstacle_rate_hz
        if now - self._last_obstacle_log >= 1.0 / rate:
            self._last_obstacle_log = now
            obstacles, weights, rows = self.filter.last_obstacle_weights()
            # ndarrays (copies): the writer thread encodes them a slice at a time
            self.flight_log.put("/obstacles", now, {
                "t_s": now, "points_ned_m": np.array(obstacles.points_ned),
                "weights": np.array(weights), "rows": np.array(rows),
            })  # fmt: skip

    def _vertical_acceleration(self, tracked: TrackedState) -> tuple[float, float] | None:
        """(a_z low-passed, dt) from consecutive odometry samples; None after a gap."""
        t = self.link.odometry.received_s
        last_v, last_t = self.last_velocity, self.last_velocity_time
        self.last_velocity, self.last_velocity_time = tracked.velocity_ned, t
        if last_v is None or last_t is None or not 1e-4 < t - last_t < 0.2:
            return None
        a_z = (tracked.velocity_ned[2] - last_v[2]) / (t - last_t)
        self._az_filtered = self._az_filtered * 0.9 + 0.1 * a_z
        return self._az_filtered, t - last_t

    def _adapt_hover(self, tracked: TrackedState, throttle: float) -> None:
        sample = self._vertical_acceleration(tracked)
        if sample is not None:
            self.thrust.adapt(throttle, sample[0], float(tracked.R_body_to_ned[2, 2]), sample[1])

    def _learn_px4_hover(self, tracked: TrackedState) -> None:
        """While PX4 flies the vehicle in the air (its takeoff, Hold), the thrust it commands
        (ATTITUDE_TARGET) against the acceleration measured says what hovering takes."""
        sample = self._vertical_acceleration(tracked)
        px4 = getattr(self.link, "px4_thrust", None)
        odo = self.link.odometry
        if sample is None or px4 is None or abs(odo.received_s - px4[0]) > 0.3:
            return
        status = self.link.status()
        if status.armed and status.landed_state == "IN_AIR":
            r33 = float(tracked.R_body_to_ned[2, 2])
            self.thrust.observe_px4(px4[1], sample[0], r33, sample[1])


# An odometry sample older than this while flying is told to the ground station (the app
# predicts through it; PX4 SITL under load was seen to pause its stream ~105 ms).
ODOMETRY_GAP_NOTICE_S = 0.15


async def run_app(params: CoreParams) -> int:
    return await CompanionApp(params).run()
