"""The safety filter as a library, on one state: a vehicle at 2 m/s towards a wall 2 m ahead.

    python examples/filter_one_state.py

Prints the composite barrier h1 (15) and what the filter does to the controller's command,
with the paper's Table II parameters and with the product's (config/default.yaml). Nothing
here touches MAVLink, Zenoh, clocks or asyncio: ``companion.safety`` is the pure core.
"""

from __future__ import annotations

import numpy as np

from companion.config import load_settings
from companion.safety import (
    CBFParams,
    ControllerGains,
    FilterParams,
    ObstacleSet,
    Reference,
    SafetyFilter,
    VehicleState,
    composite_cbf,
    reference_control,
)


def filter_once(cbf: CBFParams, filter_params: FilterParams, gains: ControllerGains):
    """One filter step on the example state; returns (h1 value, the filter's result)."""
    x = np.array([0.0, 0.0, -1.3])  # NED position [m]
    v = np.array([2.0, 0.0, 0.0])  # NED velocity [m/s], north towards the wall
    R = np.eye(3)  # body FRD -> NED: level, facing north
    T = cbf.mass * cbf.g  # thrust [N] along -body z: a hover
    # A wall 2 m north, 0.2 m voxels: what perception hands the filter.
    ys, zs = np.meshgrid(np.arange(-2.0, 2.01, 0.2), np.arange(-2.5, 0.01, 0.2))
    wall = np.column_stack([np.full(ys.size, 2.0), ys.ravel(), zs.ravel()])

    value = composite_cbf(x, v, R, T, wall, cbf)
    state = VehicleState.create(x, v, R, T)
    # The operator asks for 2 m/s on, into the wall.
    u_ref = reference_control(state, Reference(velocity_ned=v), gains, cbf.mass, cbf.g).u_ref
    safety = SafetyFilter(cbf, filter_params)  # builds the OSQP problem once
    result = safety.step(state, u_ref, ObstacleSet.from_points(wall), dt_s=0.01)
    return value, result


def main() -> None:
    product = load_settings()  # config/default.yaml, validated
    for name, params in (
        ("the paper's Table II", (CBFParams(), FilterParams(), ControllerGains())),
        ("the product's defaults", (product.cbf, product.filter, product.controller)),
    ):
        value, result = filter_once(*params)
        print(f"{name}:")
        print(f"  h1 = {value.h:.3f}, Lf h1 = {value.Lf_h:.3f}, nu0 min = {value.nu0_min:.3f}")
        print(f"  u_ref  = {np.round(result.u_ref, 3)}  (roll, pitch, yaw rate rad/s; tau N/s)")
        print(f"  u_safe = {np.round(result.u_safe, 3)}")
        print(f"  active: {', '.join(result.active) or 'none'}; solver {result.solver_status}")


if __name__ == "__main__":
    main()
