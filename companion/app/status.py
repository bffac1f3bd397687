"""What the app tells about itself: the operator channel's ``status`` reply, the one line
``systemctl status`` shows, and when systemd hears it is ready. Read-only views of the app;
nothing here changes what it does."""

from __future__ import annotations

import math

from . import state_machine as sm


def status_report(app) -> dict:
    """The ``status`` reply of the operator channel (edges/operator.py)."""
    r = app.last_result
    sub = app.teleop.subscriber
    px4 = app.link.status() if app.state != sm.State.CONNECTING else None
    log_path = None if app.flight_log is None else app.flight_log.path
    return {
        "state": app.state.value,
        "mode": app.mode.value,
        "fault": app.fault,
        "engage_failed": app.engage_failure,
        "engage_blocked": app.engage_blocked,
        "external_odometry": None
        if app.external_odometry is None
        else app.external_odometry.forwarder.report(),
        "odometry_gaps": app.odometry.stats.gaps,
        "odometry_longest_gap_s": app.odometry.stats.longest_s,
        "predicted_ticks": app.odometry.stats.predicted_ticks,
        "px4_mode": px4.flight_mode if px4 else None,
        "ticks": app.stats.ticks,
        "overruns": app.stats.overruns,
        "hover_throttle": app.thrust.hover_throttle,
        "climbing": app.reference.climbing,
        # The estimate flown on (PX4's odometry, made consistent), and the ground it
        # took off from: what "the altitude asked" is measured against.
        "position_ned": None
        if app.last_tracked is None
        else app.last_tracked.position_ned.tolist(),
        "takeoff_ground_z_ned": app.engage.ground_z_ned,
        "h1": None if r is None else r.h1,
        "nu0_min": None if r is None else r.nu0_min,
        "filter_active": None if r is None else list(r.active),
        "perception_stale": app.perception.stale,
        "obstacles": app.obstacles.latest().count,
        # Kept beyond eps from static points for the estimate's error (obstacle_source.py).
        "eps_margin_m": app.obstacles.margin_m,
        # Sets perception mapped before an estimator reset it had not yet followed.
        "obstacle_sets_refused": app.obstacles.refused_old_frame,
        "clouds": app.perception.clouds,
        "teleop": app.teleop.reason,
        "teleop_received": None if sub is None else sub.received,
        "teleop_rejected": None if sub is None else sub.rejected,
        "teleop_foreign": None if sub is None else sub.foreign,
        "statustexts": [text for _, _, text in app.notices.sent],
        "flight_log": None if log_path is None else str(log_path),
        "flight_log_problem": None if app.flight_log is None else app.flight_log.problem,
    }


def service_line(app) -> str:
    """One line for ``systemctl status``: what the app is doing, and what is wrong."""
    st = sm.State
    state = app.state
    if state == st.CONNECTING:
        text = f"waiting for PX4 at {app.settings.px4.connection_url}"
    elif state == st.WAITING_ODOMETRY:
        text = "PX4 connected; waiting for healthy odometry"
    elif state == st.STREAMING:
        text = f"streaming setpoints; waiting for the {app.mode.value} to engage"
    elif state == st.ENGAGING:
        text = "engaging Offboard"
    elif state == st.FLYING:
        r = app.last_result
        active = r is not None and bool(r.active)
        text = f"armed, in Offboard; filter {'active' if active else 'idle'}"
    elif state == st.ENGAGE_FAILED:
        text = f"engage_failed: {app.engage_failure}; an explicit engage retries"
    elif state == st.YIELDED:
        text = "yielded: PX4 flies (left Offboard or not engaged since start)"
    else:
        text = f"holding: {app.fault or 'Hold commanded'}"
    process = app.perception.process
    if process is not None:
        if process.failed:
            text += "; perception FAILED (its process kept dying): braking to a hover"
        elif process.clouds == 0:
            text += "; perception: waiting for the first cloud"
        elif app.perception.stale:
            text += "; perception STALE: braking to a hover"
    if app.fault and state != st.HOLDING:
        text += f"; fault: {app.fault}"
    log_problem = None if app.flight_log is None else app.flight_log.problem
    if log_problem:
        text += f"; flight log: {log_problem}"
    return text


class ServiceReporter:
    """The service line to systemd at most every ``period_s``, and READY=1 once PX4 is
    connected and perception (if configured) has its first cloud."""

    def __init__(self, notifier, period_s: float = 0.5) -> None:
        self.notifier = notifier
        self.period_s = period_s
        self._last_s = -math.inf

    def update(self, app, now: float, force: bool = False) -> None:
        if not self.notifier.enabled or (not force and now - self._last_s < self.period_s):
            return
        self._last_s = now
        self.notifier.status(service_line(app))
        process = app.perception.process
        perception_up = process is None or process.clouds > 0
        if app.state != sm.State.CONNECTING and perception_up:
            self.notifier.ready()  # once: PX4 connected and perception up
