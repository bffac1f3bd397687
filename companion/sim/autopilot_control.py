"""The mocked PX4's own flight controller for its AUTO modes (takeoff, hold, land).

A plain cascaded position -> attitude -> rate controller, written independently of the app's
geometric controller; it only needs to hover, climb and descend like PX4 would.
"""

from __future__ import annotations

import math

import numpy as np

from .vehicle import VehiclePhysics


def hold_position(
    vehicle: VehiclePhysics,
    target_ned: np.ndarray,
    yaw_rad: float,
    max_speed_m_s: float = 1.0,
    max_climb_m_s: float = 1.0,
) -> tuple[np.ndarray, float]:
    """Rate setpoint (FRD, rad/s) and throttle (0..1) flying to ``target_ned`` and staying."""
    c = vehicle.config
    err = target_ned - vehicle.position_ned
    v_sp = 1.2 * err
    horiz = math.hypot(v_sp[0], v_sp[1])
    if horiz > max_speed_m_s:
        v_sp[:2] *= max_speed_m_s / horiz
    v_sp[2] = float(np.clip(v_sp[2], -max_climb_m_s, max_climb_m_s))
    a_sp = 2.5 * (v_sp - vehicle.velocity_ned)
    a_sp[:2] = np.clip(a_sp[:2], -4.0, 4.0)
    # Thrust vector (NED force per mass, pointing where the body's -z must point).
    f = np.array([a_sp[0], a_sp[1], a_sp[2] - c.gravity_m_s2])
    f[2] = min(f[2], -0.3 * c.gravity_m_s2)
    z_body_des = -f / np.linalg.norm(f)  # body z (down) axis in NED
    R = vehicle.R
    thrust_n = float(-f @ R[:, 2]) * c.mass_kg
    x_c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    y_des = np.cross(z_body_des, x_c)
    y_des /= np.linalg.norm(y_des)
    x_des = np.cross(y_des, z_body_des)
    R_des = np.column_stack((x_des, y_des, z_body_des))
    E = R_des.T @ R - R.T @ R_des
    e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
    rates = -6.0 * e_R
    # The mock knows its own thrust curve (it is the autopilot): invert it.
    hover = c.mass_kg * c.gravity_m_s2
    throttle = float(np.clip(c.hover_throttle * max(thrust_n, 0.0) / hover, 0.0, 1.0))
    return rates, throttle
