"""What the app writes to the flight log, record by record: the schema in one place.

``/control`` once a tick (the state flown on, the reference, the filter's result, what was
sent), ``/obstacles`` at ``flight_log.obstacle_rate_hz`` (the points the filter saw, with
their weights in the composite barrier (19)), ``/cloud`` about once a second (a decimated scan
in NED). Arrays that the writer thread encodes later are copies: the tick goes on with its own.
``SCHEMAS`` are the channels' JSON schemas, which ``log.py`` writes into each file;
``analysis/`` and ``companion plot`` read the records back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The channels' JSON schemas, written into each file (Foxglove's plot panel reads them).
_NUM = {"type": "number"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_VEC4 = {"type": "array", "items": _NUM, "minItems": 4, "maxItems": 4}
SCHEMAS: dict[str, dict] = {
    "/control": {
        "title": "companion.Control",
        "type": "object",
        "properties": {
            "t_s": _NUM,
            "state": {"type": "string"},
            "predicted": {"type": "boolean"},  # the state is model (9)'s prediction
            "odometry_age_s": _NUM,
            "position_ned_m": _VEC3,
            "velocity_ned_m_s": _VEC3,  # what the app flies on (velocity_estimate.py)
            "velocity_bias_ned_m_s": _VEC3,  # its correction of PX4's velocity
            "R_body_to_ned": {"type": "array", "items": _NUM},
            "reference_velocity_ned_m_s": _VEC3,
            "command_velocity_ned_m_s": {"type": ["array", "null"], "items": _NUM},
            "u_ref": _VEC4,
            "u_safe": _VEC4,
            "throttle": _NUM,
            "thrust_estimate_n": _NUM,
            "hover_throttle": _NUM,
            "disturbance_ned_m_s2": _VEC3,
            "h1": _NUM,
            "h2": _NUM,
            "nu0_min": _NUM,
            "eps_margin_m": _NUM,
            # the robust chain's delta_a this tick (core/model_error.py, core/thrust.py)
            "accel_margin_m_s2": _NUM,
            "nu1_min": _NUM,
            "nu2_min": _NUM,
            "active": {"type": "array", "items": {"type": "string"}},
            "relaxed": {"type": "array", "items": {"type": "string"}},
            "solver_status": {"type": "string"},
            "compute_us": _NUM,
            "qp_iterations": {"type": "integer"},  # OSQP's, summed over the relaxation's solves
            "tick_dt_s": _NUM,  # since the last tick: the loop's timing as flown
            "intervention": _VEC4,  # u_safe - u_ref (Fig. 3, bottom)
            "intervention_norm": _NUM,  # |u_safe - u_ref|
            "velocity_error_ned_m_s": _VEC3,  # v - v_ref (Fig. 3, centre)
            "tracking_error_m_s": _NUM,  # |v - v_ref|
            "virtual_obstacle_ned_m": {"type": ["array", "null"], "items": _NUM},  # (17)
            "n_obstacles": {"type": "integer"},
        },
    },
    "/obstacles": {
        "title": "companion.Obstacles",
        "type": "object",
        "properties": {
            "t_s": _NUM,
            "points_ned_m": {"type": "array", "items": _VEC3},
            "weights": {"type": "array", "items": _NUM},  # lambda_i in its row's h1
            "rows": {"type": "array", "items": {"type": "integer"}},  # its sector
        },
    },
    "/cloud": {
        "title": "companion.Cloud",
        "type": "object",
        "properties": {
            "t_s": _NUM,
            "scan_stamp_s": _NUM,
            "points_ned_m": {"type": "array", "items": _VEC3},
        },
    },
    "/events": {
        "title": "companion.Event",
        "type": "object",
        "properties": {"t_s": _NUM, "event": {"type": "string"}, "detail": {"type": "object"}},
    },
}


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
    accel_margin_m_s2: float = 0.0,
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
        "accel_margin_m_s2": accel_margin_m_s2,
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
