"""The asyncio orchestrator: the composition root, the lifecycle and the tick.

Per tick, data flows one way on one snapshot of the odometry (command_flow.py): the state
predicted to when the command acts -> reference -> u_ref -> safety filter (latest obstacles)
-> u_safe -> throttle -> AttitudeRate setpoint -> bookkeeping once it is out. Beside it:
connect.py, status.py, perception_link.py, hover_learning.py, watchdog.py, transitions.py.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import time

from ..config import CoreParams, is_simulator
from ..core.actuation_delay import CommandsInFlight
from ..core.disturbance import HorizontalDisturbance
from ..core.filter import SafetyFilter
from ..core.model_error import AccelerationErrorBound
from ..core.thrust import ThrustInterface
from ..core.velocity_reference import VelocityReference
from ..edges.operator import OperatorChannel
from ..edges.px4 import Px4Link
from ..edges.service import ServiceNotifier
from ..flightlog.log import FlightLog, open_flight_log
from ..teleop.mapping import stick_mapping
from . import external_odometry, transitions
from . import state_machine as sm
from .command_flow import CommandFlow, TickPass
from .connect import connect_px4
from .drills import run_tick_drills
from .engage import EngageSettings
from .engage_runner import EngageRunner
from .faults import EXCEPTION_QUIET_TICKS, FaultKind, FaultLatch, Health
from .ground_notices import GroundNotices
from .hover_learning import HoverLearning
from .loop import LoopStats, OdometryWake, collect_after_tick, realtime_loop, run_ticks
from .obstacle_source import ObstacleSource
from .odometry_timing import OdometryTracker, TrackedState, odometry_problem
from .perception_link import PerceptionLink
from .realtime import SWEEP_TICKS, blocking_executor, sweep_new_threads
from .status import ServiceReporter, service_line, status_report
from .teleop_input import TeleopInput
from .watchdog import LoopWatchdog

log = logging.getLogger("companion.app")

# An odometry sample older than this while flying is told to the ground station (the app
# predicts through it; PX4 SITL under load was seen to pause its stream ~105 ms).
ODOMETRY_GAP_NOTICE_S = 0.15
# The states in which setpoints stream (PX4 needs them before and after Offboard).
COMMANDING = (sm.State.STREAMING, sm.State.ENGAGING, sm.State.FLYING, sm.State.YIELDED,
              sm.State.HOLDING, sm.State.ENGAGE_FAILED)  # fmt: skip


class CompanionApp:
    def __init__(self, params: CoreParams, link: Px4Link | None = None,
                 notifier: ServiceNotifier | None = None) -> None:  # fmt: skip
        s = params.settings
        self.params, self.settings = params, s
        self.notifier = notifier or ServiceNotifier()
        self.reporter = ServiceReporter(self.notifier)
        self.link = link or Px4Link(s.px4.connection_url)
        self.mode = sm.EngageMode(s.px4.engage)
        self.state = sm.State.CONNECTING
        self.filter = SafetyFilter(params.cbf, params.filter)
        self.filter_enabled = s.filter.enabled
        if not self.filter_enabled:
            log.warning("event=filter_disabled reason=config (simulation only): u_ref is sent")
        self.thrust = ThrustInterface(
            params.cbf.mass, params.cbf.g, s.px4.hover_throttle,
            s.px4.thrust_estimate_time_constant_s, 4.0 if s.px4.adapt_hover_throttle else None,
        )  # fmt: skip
        self.hover = HoverLearning(self.thrust)
        op = s.operator
        self.reference = VelocityReference(
            op.max_speed_m_s, max_accel_m_s2=s.teleop.max_accel_m_s2,
            max_jerk_m_s3=s.teleop.max_jerk_m_s3, max_descent_m_s=op.max_descent_m_s,
            max_yaw_rate_rad_s=op.max_yaw_rate_rad_s,
        )  # fmt: skip
        ob = s.obstacles
        self.obstacles = ObstacleSource(
            ob.static_points_ned, ob.estimate_sigmas, ob.max_estimate_margin_m
        )
        self.operator = OperatorChannel(
            self.status, op.allow_fault_injection, self.stats_window,
            allow_engage=is_simulator(s), allow_steer=is_simulator(s),
        )  # fmt: skip
        self.teleop = TeleopInput(
            s.teleop.source, s.teleop.timeout_s, self.operator, mapping=stick_mapping(s)
        )
        self.flight_log: FlightLog | None = None
        self.notices = GroundNotices(self._send_status_text)
        self.perception = PerceptionLink(s.perception, self.obstacles, self.notices)
        # How blocking PX4 commands run: in a worker thread; the fast simulation, whose link
        # answers at once, runs them inline so that simulated time stays deterministic.
        self.blocking = asyncio.to_thread
        self.stats = LoopStats()
        self.period_s = params.control_period_s
        self.stop_event = asyncio.Event()
        self.faults = FaultLatch()
        self._ticks_since_exception = EXCEPTION_QUIET_TICKS
        self.engage_failure: str | None = None
        px4 = s.px4
        engage = EngageSettings(
            timeout_s=px4.engage_timeout_s, confirm_timeout_s=px4.engage_confirm_timeout_s,
            max_backoff_s=px4.engage_max_backoff_s,
        )  # fmt: skip
        self.engage = EngageRunner(
            self.link, engage, px4.takeoff_altitude_m, lambda fn, *a: self.blocking(fn, *a)
        )
        self.odometry = OdometryTracker(
            s.px4.odometry_timeout_s, 1.0 / s.px4.odometry_rate_hz, params.cbf.mass, params.cbf.g,
            s.px4.velocity_consistency_time_constant_s,
        )  # fmt: skip
        self.disturbance = HorizontalDisturbance()
        window_s = s.cbf.model_error_window_s  # None: the error is not measured
        self.model_error = (
            None if window_s is None else AccelerationErrorBound(window_s, s.cbf.model_error_hold_s)
        )
        self.in_flight = CommandsInFlight(s.px4.actuation_lag_s, s.px4.rate_lag_s)
        self.last_tick_end = time.monotonic()
        self.watchdog = LoopWatchdog(
            s.loop.stall_timeout_s, lambda: self.last_tick_end,
            lambda: self.state in (sm.State.FLYING, sm.State.ENGAGING), self.link.hold,
        )  # fmt: skip
        self._last_command_s: float | None = None
        self._wake: OdometryWake | None = None
        self.last_tracked: TrackedState | None = None
        self.last_result = None
        self.streaming_since: float | None = None
        self.exit_code = 0
        self.flow = CommandFlow(self)
        self._offboard_seen_off = False
        self._offboard_left_since_stop = False
        self.external_odometry = None  # ExternalOdometry, when configured
        self.odometry_source_lost = False
        self.engage_blocked: str | None = None  # why PX4's setup allows no engage, if so

    @property
    def fault(self) -> str | None:
        """The latched fault's reason (faults.py), if any."""
        return self.faults.reason

    def status(self) -> dict:
        return status_report(self)

    def service_status(self) -> str:
        return service_line(self)

    def stats_window(self, reset: bool) -> dict:
        return self.stats.window(reset)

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
            if await connect_px4(self):
                self.state = sm.State.WAITING_ODOMETRY
                if self.settings.external_odometry.enabled:
                    self.external_odometry = external_odometry.ExternalOdometry(self)
                    tasks.append(loop.create_task(external_odometry.set_ekf_origin(self)))
                if self.settings.perception.enabled:
                    self.perception.start(self.flight_log)
                self.watchdog.start()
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
            self.reporter.update(self, time.monotonic(), force=True)
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self.stop_event.wait(), 0.2)

    def open_edges(self) -> None:
        """The teleop source and the flight log; the loop only ever polls them."""
        s = self.settings
        self.teleop.open(s.teleop)
        if s.flight_log.directory or s.foxglove_live.enabled:
            self.flight_log = open_flight_log(s)
            self.flight_log.event(time.monotonic(), "start", config_mode=self.mode.value)

    def _on_signal(self, sig: signal.Signals) -> None:
        log.warning("event=signal signal=%s state=%s", sig.name, self.state.value)
        self.stop_event.set()
        if self._wake is not None:
            self._wake()  # the loop may be waiting for odometry

    async def _shutdown(self) -> None:
        self.notifier.stopping(self.fault or "asked to stop")
        if self.state in (sm.State.FLYING, sm.State.ENGAGING):
            log.warning("event=hold reason=shutdown")
            with contextlib.suppress(Exception):
                await asyncio.wait_for(asyncio.to_thread(self.link.hold), 3.0)
        self.watchdog.stop()
        self.stats.log_summary()
        self.perception.stop()
        if self.external_odometry is not None:
            self.external_odometry.stop()
        if self.teleop.subscriber is not None:
            self.teleop.subscriber.close()
        if self.flight_log is not None:
            self.flight_log.event(time.monotonic(), "stop", fault=self.fault)
            self.flight_log.close()
        self.link.close()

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
                self._tick_ended, self.stop_event, wake, self.period_s, lp.phase_lock_offset_s,
            )  # fmt: skip

    def _guarded_tick(self, now: float) -> None:
        try:
            self.tick(now)
            self._ticks_since_exception += 1
        except Exception as exc:
            log.exception("event=tick_exception")
            self._ticks_since_exception = 0
            self.raise_fault(FaultKind.EXCEPTION, f"exception in tick: {exc!r}")

    def _tick_ended(self, now: float, latency_s: float, compute_s: float, by_sample: bool) -> None:
        end = now + compute_s
        self.last_tick_end = end
        self.notifier.watchdog(end)  # only a finished tick feeds systemd's watchdog
        self.reporter.update(self, end)
        if self.stats.record(now, latency_s, compute_s, self.period_s * 1.5):
            limit = self.settings.loop.max_consecutive_overruns
            if self.stats.consecutive_overruns >= limit:
                overran = self.stats.consecutive_overruns
                self.raise_fault(FaultKind.OVERRUN, f"loop overran {overran} ticks in a row")
        collect_after_tick(self.stats.ticks)
        if self.stats.ticks % SWEEP_TICKS == 0:
            sweep_new_threads(self.settings.loop.realtime_priority)

    def block_engage(self, reason: str) -> None:
        """PX4's setup does not fit the app's: no auto or operator engage (estimator_setup.py)."""
        if self.engage_blocked is None:
            self.engage_blocked = reason
            log.error("event=engage_blocked reason=%r", reason)
            self.notifier.status(f"not engaging: {reason}")

    def raise_fault(self, kind: FaultKind, reason: str) -> None:
        if self.faults.raise_fault(kind, reason):
            log.error("event=fault reason=%r state=%s", reason, self.state.value)

    def tick(self, now: float) -> None:
        """One tick at ``now`` (monotonic s): inputs, state machine, the data flow, the
        setpoint. The loop calls it on each odometry sample; the fast simulation on
        simulated time."""
        run_tick_drills(self.operator)
        odo = self.link.odometry  # one snapshot: MAVSDK's thread may replace it mid-tick
        tracked = self.odometry.update(now, odo, self.thrust.thrust_estimate_n)
        self.last_tracked = tracked
        if tracked.reset_jump_ned is not None:
            transitions.follow_estimator_reset(
                self, now, tracked.reset_jump_ned, tracked.reset_turn_rad
            )
        status = self.link.status()
        if self.state == sm.State.FLYING and not tracked.usable:
            self.raise_fault(FaultKind.ODOMETRY, odometry_problem(odo, tracked))
        elif self.state == sm.State.FLYING and tracked.sample_age_s > ODOMETRY_GAP_NOTICE_S:
            self.notices.odometry_gap(now, tracked.sample_age_s)
        external_odometry.tell_ground(self, now)
        if self.watchdog.tripped.is_set():
            self.raise_fault(FaultKind.STALL, "control loop stalled (watchdog)")
        if self.state == sm.State.ENGAGING:
            self.engage.update(now, status)
        if status.connected and status.flight_mode != "OFFBOARD":
            self._offboard_seen_off = self._offboard_left_since_stop = True
        health = Health(
            tracked.usable, self.stats.consecutive_overruns, self._ticks_since_exception
        )
        inputs = sm.Inputs(
            connected=status.connected,
            odometry_fresh=tracked.usable,
            px4_offboard=status.flight_mode == "OFFBOARD",
            px4_armed=status.armed,
            px4_in_air=status.landed_state == "IN_AIR",
            streaming_s=0.0 if self.streaming_since is None else now - self.streaming_since,
            engage_requested=self._engage_requested(),
            fault=self.fault,
            engage_done=self.engage.done,
            engage_failed=self.engage.failed,
            offboard_seen_off=self._offboard_seen_off,
            fault_cause_present=self.faults.cause_present(health),
            offboard_left_since_stop=self._offboard_left_since_stop,
            engage_blocked=self.engage_blocked,
        )
        result = sm.step(self.state, self.mode, inputs)
        if result.consumed_engage:
            self.operator.take_engage()
            if result.state == self.state:
                log.warning("event=engage_refused reason=%r", result.reason)
        if result.state != self.state:
            transitions.change_state(self, now, result, tracked)
        transitions.act(self, now, result.action, status, tracked)
        if self.state in COMMANDING and tracked.usable:
            self._command(
                TickPass(now, self._tick_dt(now), tracked, odo, self.state == sm.State.FLYING)
            )
            if self.streaming_since is None:
                self.streaming_since = now
        else:
            self.streaming_since = None

    # -- one pass of the data flow (command_flow.py) ----------------------------------------
    def _command(self, p: TickPass) -> None:
        """Predict the state, the reference, the filter, the setpoint, and what follows it."""
        if not p.in_control:
            self.flow.stand_by(p)  # PX4 flies: follow it
        self.flow.predict(p)
        self.flow.reference(p)
        self.flow.filter(p)
        self.flow.send(p)
        self.flow.after_setpoint(p)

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

    def _engage_requested(self) -> bool:
        """The engage request: the local operator channel's, or the joystick button's."""
        if self.teleop.take_engage():
            log.info("event=engage_requested source=joystick")
            self.operator.engage_requested = True
        return self.operator.engage_requested


async def run_app(params: CoreParams) -> int:
    return await CompanionApp(params).run()
