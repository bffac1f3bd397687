"""One pass of the data flow, step by step: what ``CompanionApp._command`` calls.

Each step reads the app's components (the thrust interface, the reference, the filter, the
obstacles, the link) and writes what it computed into the ``TickPass``, which the next step
reads: the state predicted to when the command acts (core/actuation_delay.py), the
reference, the filter's result (core/filter.py), what was sent, and, after the setpoint is
out, the bookkeeping that acts from the next tick on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..core.controller import reference_control
from ..core.filter import COLLISION
from ..core.frames import yaw_of
from ..core.model import VehicleState, acceleration_ned
from ..core.standby import standby_setpoint
from ..flightlog.records import ThrustRecord, control_record, obstacles_record
from . import state_machine as sm
from .faults import FaultKind
from .ground_notices import braking_obstacle_offset
from .odometry_timing import TrackedState
from .perception_link import pose_unvouched
from .setpoint_guard import guard_setpoint


@dataclass
class TickPass:
    """One pass of the data flow: what each step of ``_command`` hands the next."""

    now: float
    dt: float  # how long this tick's command is held
    tracked: TrackedState
    odo: object  # the link's Odometry sample this tick runs on
    in_control: bool  # the app flies (FLYING); otherwise PX4 does and the app stands by
    state: VehicleState | None = None  # predicted to when this tick's command acts
    thrust_n: float = 0.0  # the thrust estimate before this tick's command
    command: object = None  # the operator's VelocityCommand, or None (hover)
    ref: object = None
    result: object = None
    u_sent: np.ndarray | None = None
    throttle_integrated: float = 0.0  # the thrust interface's throttle, before the guard
    throttle_sent: float = 0.0
    accel_margin_m_s2: float = 0.0  # the barrier's delta_a this tick


class CommandFlow:
    def __init__(self, app) -> None:
        self.app = app
        self._last_obstacle_log = -math.inf

    def stand_by(self, p: TickPass) -> None:
        """PX4 flies; our estimates follow what holding the attitude would need."""
        a = self.app
        cbf, R = a.params.cbf, p.tracked.R_body_to_ned
        a.thrust.reset(cbf.mass * cbf.g / max(float(R[2, 2]), 0.5))
        a.disturbance.reset()
        if a.model_error is not None:
            a.model_error.reset()
        if a.reference.anchor_ned is None or a.state != sm.State.YIELDED:
            a.reference.reset(p.tracked.position_ned, yaw_of(R), None)
        a.in_flight.clear()
        if p.tracked.new_sample:
            px4_thrust = getattr(a.link, "px4_thrust", None)
            a.hover.from_px4(p.odo.received_s, p.tracked, px4_thrust, a.link.status)

    def predict(self, p: TickPass) -> None:
        """What this tick decides acts once the commands already in flight have."""
        a = self.app
        t, cbf = p.tracked, a.params.cbf
        p.thrust_n = a.thrust.thrust_estimate_n
        now_state = VehicleState(t.position_ned, t.velocity_ned, t.R_body_to_ned, p.thrust_n)
        rates = None if p.odo is None else p.odo.rates_frd_rad_s
        p.state = a.in_flight.predict(
            now_state, p.now, cbf.mass, cbf.g, a.disturbance.estimate_ned, rates
        )

    def reference(self, p: TickPass) -> None:
        """The operator's command (none without fresh perception: brake to a hover) shaped
        into the controller's reference."""
        a = self.app
        perception_ok = a.perception.fresh(p.now, a.state == sm.State.FLYING)
        yaw = yaw_of(p.tracked.R_body_to_ned)
        p.command = a.teleop.command(p.now, yaw) if p.in_control and perception_ok else None
        p.ref = a.reference.update(p.tracked.position_ned, p.command, p.dt)

    def filter(self, p: TickPass) -> None:
        """u_ref from the geometric controller, made safe by the filter (core/filter.py)."""
        a = self.app
        cbf, disturbance = a.params.cbf, a.disturbance.estimate_ned
        u_ref = reference_control(
            p.state, p.ref, a.params.controller, cbf.mass, cbf.g, disturbance
        ).u_ref
        # The barrier's delta_a (docs/design.md, "One robust barrier"): the model's
        # acceleration error measured over the last window, and right after a hand-over,
        # before a window is full, the error the hover throttle being learnt may still have.
        learning = a.thrust.acceleration_error_bound_m_s2(a.settings.px4.hover_throttle_uncertainty)
        measured = 0.0 if a.model_error is None else a.model_error.bound_m_s2
        margin = p.accel_margin_m_s2 = max(learning, measured)
        variance = None if p.odo is None else p.odo.position_variance_ned_m2
        eps_margin_m = a.obstacles.eps_margin_m(variance)
        # The state was predicted over the actuation lag on the model's acceleration: its
        # velocity is off by up to delta_a times the lag.
        speed_margin = margin * a.settings.px4.actuation_lag_s
        p.result = a.filter.step(
            p.state,
            u_ref,
            a.obstacles.latest(),
            p.dt,
            margin,
            disturbance,
            eps_margin_m,
            speed_margin,
        )
        a.last_result = p.result
        if p.result.active:
            a.stats.filter_active_ticks += 1

    def send(self, p: TickPass) -> None:
        """The thrust rate integrated to a throttle (or the standby setpoint while PX4
        flies), guarded (setpoint_guard.py), out to PX4."""
        a = self.app
        u_sent = p.result.u_safe if a.filter_enabled else p.result.u_ref
        thrust = a.thrust.command(float(u_sent[3]), p.dt)
        if thrust.saturated:  # what flies is the thrust rate the throttle could give
            u_sent = u_sent.copy()
            u_sent[3] = (a.thrust.thrust_estimate_n - p.thrust_n) / p.dt
        if p.in_control:
            rates_out, throttle_out = u_sent[:3], thrust.throttle
        else:  # PX4 may fly it before the app knows (core/standby.py): level and brake
            rates_out, throttle_out = standby_setpoint(
                p.tracked.velocity_ned, p.tracked.R_body_to_ned, a.thrust.hover_throttle,
                a.params.cbf.g,
            )  # fmt: skip
            u_sent = np.array([*rates_out, 0.0])
        rates, throttle, problem = guard_setpoint(rates_out, throttle_out, a.thrust.hover_throttle)
        if problem is not None:
            a.raise_fault(FaultKind.EXCEPTION, problem)
        a.link.send_rates_thrust(rates, throttle)
        a.stats.to_send_s.append(time.monotonic() - p.now)
        p.u_sent, p.throttle_integrated, p.throttle_sent = u_sent, thrust.throttle, throttle

    def after_setpoint(self, p: TickPass) -> None:
        """Once the setpoint is out: notices, the commands in flight, the disturbance and
        hover learning (they act from the next tick), the log, the pose to perception."""
        a = self.app
        t, R, cbf = p.tracked, p.tracked.R_body_to_ned, a.params.cbf
        if p.in_control and a.filter_enabled:  # a notice may search the obstacles
            a.notices.filter_step(
                p.now, any(name.startswith(COLLISION) for name in p.result.active),
                float(np.linalg.norm(p.result.intervention)),
                lambda: braking_obstacle_offset(
                    t.position_ned, p.result.virtual_obstacle_ned, a.obstacles.latest().points_ned
                ),
                yaw_of(R),
            )  # fmt: skip
        a.odometry.commanded(p.u_sent)
        if p.in_control:
            a.in_flight.sent(p.u_sent, p.now)
        if p.in_control and t.new_sample:
            received_s = p.odo.received_s
            if a.model_error is not None:
                a_model = acceleration_ned(R, p.thrust_n, cbf.mass, cbf.g)
                a_model += a.disturbance.estimate_ned  # (9b) as the barrier has it
                a.model_error.update(received_s, t.velocity_ned, a_model)
            a.disturbance.update(received_s, t.velocity_ned, R, p.thrust_n, cbf.mass, cbf.g)
            a.hover.from_own_throttle(received_s, t, p.throttle_integrated)
        if a.flight_log is not None:
            self.log_tick(p)
        if t.new_sample and a.perception.process is not None:
            status = a.link.status()
            unvouched = pose_unvouched(
                getattr(a.link, "estimator_flags", None), p.now, status.armable,
                status.armed,
            )  # fmt: skip
            a.perception.hand_pose(p.odo, unvouched)

    def log_tick(self, p: TickPass) -> None:
        """One /control record (flightlog/records.py), the obstacles now and then."""
        a = self.app
        thrust = ThrustRecord(p.throttle_sent, a.thrust.thrust_estimate_n, a.thrust.hover_throttle)
        a.flight_log.put("/control", p.now, control_record(
            p.now, a.state.value, p.tracked, p.ref, p.command, p.result, p.dt, thrust,
            a.disturbance.estimate_ned, a.odometry.velocity.bias_ned,
            a.obstacles.margin_m, p.accel_margin_m_s2,
        ))  # fmt: skip
        if p.now - self._last_obstacle_log >= 1.0 / a.settings.flight_log.obstacle_rate_hz:
            self._last_obstacle_log = p.now
            obstacles, weights, rows = a.filter.last_obstacle_weights()
            a.flight_log.put(
                "/obstacles", p.now, obstacles_record(p.now, obstacles.points_ned, weights, rows)
            )
