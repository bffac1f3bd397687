"""The stable library entry point of the safety core.

    from companion.safety import CBFParams, composite_cbf
    value = composite_cbf(x, v, R, T, obstacles, CBFParams())
    value.h, value.Lf_h, value.Lg_h        # h1 of (15), Lf h1, Lg h1 (shape (4,))

``x, v``: length-3 NED position [m] and velocity [m/s]; ``R``: 3x3 body(FRD)-to-NED rotation;
``T``: thrust [N] along -body z; ``obstacles``: (N, 3) NED points [m] or an ObstacleSet.
``Lg_h`` is ordered for ``u = [Omega_x, Omega_y, Omega_z, tau]`` (body rates in rad/s, thrust
rate in N/s). Everything here is pure computation: no I/O, threads or clocks.
"""

from __future__ import annotations

from .core.cbf import CBFWorkspace, CompositeCBFValue, NuChain, composite_cbf, nu_chain
from .core.controller import ControlReference, InvalidReferenceError, Reference, reference_control
from .core.filter import (
    RELAXATION_ORDER,
    FilterResult,
    InvalidInputError,
    SafetyFilter,
    relaxation_sequence,
)
from .core.model import InvalidStateError, VehicleState, propagate
from .core.obstacles import ObstacleSet, ObstacleShapeError
from .core.params import CBFParams, ControllerGains, FilterParams, ParameterError
from .core.thrust_barrier import ThrustBarrierValue, thrust_barrier

__all__ = [
    "RELAXATION_ORDER",
    "CBFParams",
    "CBFWorkspace",
    "CompositeCBFValue",
    "ControlReference",
    "ControllerGains",
    "FilterParams",
    "FilterResult",
    "InvalidInputError",
    "InvalidReferenceError",
    "InvalidStateError",
    "NuChain",
    "ObstacleSet",
    "ObstacleShapeError",
    "ParameterError",
    "Reference",
    "SafetyFilter",
    "ThrustBarrierValue",
    "VehicleState",
    "composite_cbf",
    "nu_chain",
    "propagate",
    "reference_control",
    "relaxation_sequence",
    "thrust_barrier",
]
