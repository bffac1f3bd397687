"""Connecting to PX4, before the loop starts: retry until PX4 answers (or a stop), check that
a configured simulator is one, ask for the odometry rate, and start the hover throttle from
PX4's own ``MPC_THR_HOVER``. The link's blocking calls run in a worker thread."""

from __future__ import annotations

import asyncio
import contextlib
import logging

from .estimator_setup import PARAMETERS, estimator_setup_problem
from .input_bounds import RATE_LIMIT_PARAMETERS, apply_px4_rate_limits
from .simulation import reports_simulation

log = logging.getLogger("companion.app")

SIMULATION_CHECK_TIMEOUT_S = 5.0  # for PX4's AUTOPILOT_VERSION, asked at connection
RETRY_S = 1.0  # after a connection error (the port taken, the serial device absent)


async def connect_px4(app) -> bool:
    """True once PX4 is connected and set up; False on a stop or a refusal to fly."""
    px4 = app.settings.px4
    log.info("event=connecting url=%s", px4.connection_url)
    while not app.stop_event.is_set():
        try:
            ok = await asyncio.to_thread(app.link.connect, px4.connect_timeout_s)
        except ConnectionError as exc:
            log.error("event=px4_connection_failed error=%r retrying in 1 s", str(exc))
            app.link.close()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(app.stop_event.wait(), RETRY_S)
            continue
        if ok:
            break
        log.warning("event=px4_not_found url=%s retrying", px4.connection_url)
    if app.stop_event.is_set():
        return False
    if px4.simulation and not await _px4_agrees_it_is_a_simulator(app):
        return False
    await asyncio.to_thread(app.link.request_rates, px4.odometry_rate_hz)
    log.info("event=connected odometry_rate_hz=%g", px4.odometry_rate_hz)
    if px4.hover_throttle_from_px4:
        await _hover_throttle_from_px4(app)
    if px4.rate_limits_from_px4:
        values = {}
        for name in RATE_LIMIT_PARAMETERS:
            values[name] = await asyncio.to_thread(app.link.read_param_float, name)
        apply_px4_rate_limits(app, values)
    await _check_estimator_setup(app)
    return not app.stop_event.is_set()


async def _check_estimator_setup(app) -> None:
    """PX4's EKF2 parameters against the configured odometry source (estimator_setup.py)."""
    values = {}
    for name in PARAMETERS:
        values[name] = await asyncio.to_thread(app.link.read_param_int, name)
    external = app.settings.external_odometry.enabled
    log.info("event=estimator_setup external_odometry=%s %s", external,
             " ".join(f"{k}={v}" for k, v in values.items()))  # fmt: skip
    problem = estimator_setup_problem(values, external)
    if problem is not None:
        app.block_engage(problem)


async def _px4_agrees_it_is_a_simulator(app) -> bool:
    """The config says simulator: PX4 must say so too (app/simulation.py), or the app
    refuses to fly (exit 2: systemd does not restart a refusal)."""
    identity = await asyncio.to_thread(app.link.autopilot_identity, SIMULATION_CHECK_TIMEOUT_S)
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
    app.notifier.status(f"refusing to fly: {why}")
    app.exit_code = 2
    app.stop_event.set()
    return False


async def _hover_throttle_from_px4(app) -> None:
    """Start the hover-throttle model from PX4's own MPC_THR_HOVER (what PX4's position
    controller hovers with); the adaptation refines it in flight."""
    value = await asyncio.to_thread(app.link.read_param_float, "MPC_THR_HOVER")
    lo, hi = app.thrust.bounds
    if value is not None and lo <= value <= hi:
        log.info("event=hover_throttle source=MPC_THR_HOVER value=%.3f", value)
        app.thrust.hover_throttle = value
    else:
        log.warning(
            "event=hover_throttle source=config value=%.3f px4=%s", app.thrust.hover_throttle, value
        )
