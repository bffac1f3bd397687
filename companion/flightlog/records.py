"""What the app writes to the flight log, record by record: the schema in one place.

``/control`` once a tick (the state flown on, the reference, the filter's result, what was
sent), ``/obstacles`` at ``flight_log.obstacle_rate_hz`` (the points the filter saw, with
their weights in the composite barrier (19)), ``/cloud`` about once a second (a decimated scan
in NED). Arrays that the writer thread encodes later are copies: the tick goes on with its own.
``log.py`` adds the channels' JSON schemas; ``analysis/`` and ``companion plot`` read them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ThrustRecord:
    """The thrust interface's side of a tick (core/thrust.py)."""

    throttle: float  # as sent
    thrust_estimate_n: float
    hover_throttle: float


def control_record(
    t_s: float,
    state: str,
    odo,
    ref,
    command,
    result,
    dt_s: float,
    thrust: ThrustRecord,
    disturbance_ned_m_s2: np.ndarray,
    velocity_bias_ned_m_s: np.ndarray,
    eps_margin_m: float,
) -> dict:
    """One ``/control`` record: ``odo`` the tracked state (app/odometry_timing.py), ``ref``
    the controller's reference, ``command`` the operator's (or None), ``result`` the filter's."""
    v_ref = np.zeros(3) if ref.velocity_ned is None else ref.velocity_ned
    velocity_error = odo.velocity_ned - v_ref
    virtual = result.virtual_obstacle_ned
    return {
        "t_s": t_s,
        "state": state,
        "predicted": odo.predicted,
        "odometry_age_s": odo.sample_age_s,
        "position_ned_m": odo.position_ned.tolist(),
        "velocity_ned_m_s": odo.velocity_ned.tolist(),
        "velocity_bias_ned_m_s": velocity_bias_ned_m_s.tolist(),
        "R_body_to_ned": odo.R_body_to_ned.ravel().tolist(),
        "reference_velocity_ned_m_s": (
            [0.0, 0.0, 0.0] if ref.velocity_ned is None else ref.velocity_ned.tolist()
        ),
        "command_velocity_ned_m_s": None if command is None else command.velocity_ned.tolist(),
        "u_ref": result.u_ref.tolist(),
        "u_safe": result.u_safe.tolist(),
        "throttle": thrust.throttle,
        "thrust_estimate_n": thrust.thrust_estimate_n,
        "hover_throttle": thrust.hover_throttle,
        "disturbance_ned_m_s2": disturbance_ned_m_s2.tolist(),
        "h1": result.h1,
        "h2": result.h2,
        "nu0_min": result.nu0_min,
        "eps_margin_m": eps_margin_m,
        "nu1_min": result.nu1_min,
        "nu2_min": result.nu2_min,
        "active": list(result.active),
        "relaxed": list(result.relaxed),
        "solver_status": result.solver_status,
        "compute_us": result.compute_time_s * 1e6,
        "qp_iterations": result.qp_iterations,
        "tick_dt_s": dt_s,
        "intervention": result.intervention.tolist(),
        "intervention_norm": float(np.linalg.norm(result.intervention)),
        "velocity_error_ned_m_s": velocity_error.tolist(),
        "tracking_error_m_s": float(np.linalg.norm(velocity_error)),
        "virtual_obstacle_ned_m": None if virtual is None else virtual.tolist(),
        "n_obstacles": result.n_obstacles,
    }


def obstacles_record(t_s: float, points_ned: np.ndarray, weights, rows) -> dict:
    """One ``/obstacles`` record: the filter's points and their weights (filter.py)."""
    return {
        "t_s": t_s,
        "points_ned_m": np.array(points_ned),
        "weights": np.array(weights),
        "rows": np.array(rows),
    }


def cloud_record(t_s: float, points_ned: np.ndarray, scan_stamp_s: float) -> dict:
    """One ``/cloud`` record: a decimated scan in NED, with the scan's own stamp."""
    return {"t_s": t_s, "scan_stamp_s": scan_stamp_s, "points_ned_m": np.array(points_ned)}
