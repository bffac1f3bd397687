"""A pure-Python closed loop of model (9): reference controller and safety filter at 100 Hz
(zero-order hold), the vehicle integrated at 1 kHz. Used by the forward-invariance tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.core.controller import Reference, reference_control
from companion.core.filter import SafetyFilter
from companion.core.model import VehicleState, propagate
from companion.core.obstacles import ObstacleSet
from companion.core.params import CBFParams, ControllerGains, FilterParams


@dataclass(frozen=True)
class LoopOutcome:
    min_distance_m: float  # to any obstacle point, over every 1 ms step
    min_nu0: float
    min_h2: float
    min_h1: float
    interventions: int
    final_state: VehicleState


def fly(
    points_ned: np.ndarray,
    start: VehicleState,
    reference: Reference,
    duration_s: float,
    with_filter: bool,
    cbf: CBFParams | None = None,
    filter_params: FilterParams | None = None,
    gains: ControllerGains | None = None,
    control_dt_s: float = 0.01,
    substeps: int = 10,
    velocity_error_ned: np.ndarray | None = None,
) -> LoopOutcome:
    """``velocity_error_ned``: what the controller and filter see is the true velocity plus
    this (the relative geometry stays true, as with a map re-registered on a drifting
    estimate: obstacles then appear to move at the estimate's error)."""
    cbf = cbf or CBFParams()
    filter_params = filter_params or FilterParams()
    gains = gains or ControllerGains()
    safety = SafetyFilter(cbf, filter_params)
    obstacles = ObstacleSet.from_points(points_ned)
    state = start
    min_dist = np.inf
    min_h2 = np.inf
    min_h1 = np.inf
    interventions = 0
    h = control_dt_s / substeps
    error = np.zeros(3) if velocity_error_ned is None else np.asarray(velocity_error_ned, float)
    for _ in range(round(duration_s / control_dt_s)):
        seen = VehicleState(
            state.position_ned, state.velocity_ned + error, state.R_body_to_ned, state.thrust_n
        )
        u_ref = reference_control(seen, reference, gains, cbf.mass, cbf.g).u_ref
        result = safety.step(seen, u_ref, obstacles, control_dt_s)
        min_h1 = min(min_h1, result.h1)
        u = result.u_safe if with_filter else u_ref
        interventions += int(result.qp_cost > 0.0)
        for _ in range(substeps):
            state = propagate(state, u, h, cbf.mass, cbf.g)
            d = points_ned - state.position_ned
            min_dist = min(min_dist, float(np.sqrt(np.einsum("ij,ij->i", d, d).min())))
            min_h2 = min(min_h2, state.thrust_n - filter_params.eps_T_n)
    return LoopOutcome(
        min_distance_m=min_dist,
        min_nu0=min_dist**2 - cbf.eps**2,
        min_h2=min_h2,
        min_h1=min_h1,
        interventions=interventions,
        final_state=state,
    )
