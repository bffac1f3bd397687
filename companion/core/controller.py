"""The geometric reference controller of the paper, eqs. (10a)-(10c) and (22).

Signs are derived for model (9) in NED, where hovering needs ``T = m g`` along ``-R e3``:

    f_d  = K_x e_x + K_v e_v + m g e3 - m a_d            (the force direction R_d e3 must take)
    T_d  = f_d . R e3                                     (10b; the printed leading minus is a slip)
    R_d  = [b1_d, b2_d, b3_d],  b3_d = f_d/|f_d|,  b2_d ~ b3_d x [cos yaw_d, sin yaw_d, 0]
    Omega = -k_R (1/2) (R_d^T R - R^T R_d)^v + R^T R_d Omega_d          (10a)
    tau   = k_T (T_d - T) + T_d'                                           (10c)

with ``e_x = x - x_d`` and ``e_v = v - v_d``. Because the model is third order, the current
acceleration ``a = g e3 - (T/m) R e3`` is part of the state, so ``f_d'``, ``b3_d'``, ``Omega_d``
and ``T_d'`` are computed exactly from the reference jerk, with no numerical differentiation.
``T_d'`` uses the attitude rate this very law commands (the true rate is an input, not state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import yaw_of
from .model import VehicleState
from .params import ControllerGains


class InvalidReferenceError(ValueError):
    """The reference handed to the controller is non-finite or malformed."""


@dataclass(frozen=True)
class Reference:
    """What the vehicle should do, in NED. Any of position or velocity may be absent.

    Velocity only (teleop): ``e_x`` is dropped. Position only: the vehicle goes there and stops
    (``v_d = 0``). ``yaw_rad`` absent holds the current heading.
    """

    position_ned: np.ndarray | None = None
    velocity_ned: np.ndarray | None = None
    acceleration_ned: np.ndarray | None = None
    jerk_ned: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float = 0.0

    def validate(self) -> None:
        for name in ("position_ned", "velocity_ned", "acceleration_ned", "jerk_ned"):
            value = getattr(self, name)
            if value is None:
                continue
            if np.shape(value) != (3,) or not np.isfinite(value).all():
                raise InvalidReferenceError(f"reference {name} must be 3 finite numbers: {value}")
        for name in ("yaw_rad", "yaw_rate_rad_s"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise InvalidReferenceError(f"reference {name} must be finite: {value}")


@dataclass(frozen=True)
class ControlReference:
    """Output of the reference controller: ``u_ref`` of (22) and what it aimed at."""

    u_ref: np.ndarray  # [Omega_x, Omega_y, Omega_z] rad/s (FRD), tau N/s
    thrust_desired_n: float
    R_desired: np.ndarray
    attitude_error: np.ndarray  # e_R of (10a)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross costs ~10x this for 3-vectors.
    return np.array(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


_ZERO3 = np.zeros(3)
_E3 = np.array([0.0, 0.0, 1.0])


def reference_control(
    state: VehicleState, ref: Reference, gains: ControllerGains, mass: float, g: float
) -> ControlReference:
    """``u_ref`` of (22) for model (9) tracking ``ref`` (state and reference must be valid)."""
    x, v, R, T = state.position_ned, state.velocity_ned, state.R_body_to_ned, state.thrust_n
    K_x = np.asarray(gains.K_x)
    K_v = np.asarray(gains.K_v)
    re3 = R[:, 2]
    a = g * _E3 - (T / mass) * re3
    a_d = ref.acceleration_ned if ref.acceleration_ned is not None else _ZERO3
    j_d = ref.jerk_ned if ref.jerk_ned is not None else _ZERO3
    v_d = ref.velocity_ned if ref.velocity_ned is not None else _ZERO3
    e_v = v - v_d
    e_v_dot = a - a_d
    if ref.position_ned is not None:
        e_x = x - ref.position_ned
        e_x_dot = e_v
    else:
        e_x = e_x_dot = _ZERO3

    f_d = K_x * e_x + K_v * e_v + (mass * g) * _E3 - mass * a_d
    f_d_dot = K_x * e_x_dot + K_v * e_v_dot - mass * j_d
    thrust_desired = float(f_d @ re3)

    f_norm = math.sqrt(float(f_d @ f_d))
    if f_norm < gains.min_thrust_direction_n:
        # Free fall commanded: no direction to align with; keep the current one.
        b3 = re3.copy()
        b3_dot = _ZERO3
    else:
        b3 = f_d / f_norm
        b3_dot = (f_d_dot - b3 * float(b3 @ f_d_dot)) / f_norm

    yaw = ref.yaw_rad if ref.yaw_rad is not None else yaw_of(R)
    yaw_rate = ref.yaw_rate_rad_s if ref.yaw_rad is not None else 0.0
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    b1c = np.array((cyaw, syaw, 0.0))
    b1c_dot = yaw_rate * np.array((-syaw, cyaw, 0.0))
    c = _cross(b3, b1c)
    c_norm = math.sqrt(float(c @ c))
    if c_norm < 1e-6:
        # Thrust axis horizontal along the heading: take the heading from the current body y.
        c = _cross(b3, R[:, 0])
        c_norm = max(math.sqrt(float(c @ c)), 1e-12)
    b2 = c / c_norm
    c_dot = _cross(b3_dot, b1c) + _cross(b3, b1c_dot)
    b2_dot = (c_dot - b2 * float(b2 @ c_dot)) / c_norm
    b1 = _cross(b2, b3)
    b1_dot = _cross(b2_dot, b3) + _cross(b2, b3_dot)
    R_d = np.column_stack((b1, b2, b3))
    # R_d' = R_d [Omega_d]x  =>  b3' = Om_y b1 - Om_x b2,  b1' = Om_z b2 - Om_y b3.
    omega_d = np.array((-float(b2 @ b3_dot), float(b1 @ b3_dot), float(b2 @ b1_dot)))

    RdT_R = R_d.T @ R
    E = RdT_R - RdT_R.T
    e_R = 0.5 * np.array((E[2, 1], E[0, 2], E[1, 0]))
    omega = -gains.k_R * e_R + RdT_R.T @ omega_d

    # T_d' = f_d' . R e3 + f_d . R (Omega x e3), with Omega x e3 = (Om_y, -Om_x, 0).
    re3_dot = R @ np.array((omega[1], -omega[0], 0.0))
    thrust_desired_dot = float(f_d_dot @ re3) + float(f_d @ re3_dot)
    tau = gains.k_T * (thrust_desired - T) + thrust_desired_dot
    u_ref = np.array((omega[0], omega[1], omega[2], tau))
    return ControlReference(u_ref, thrust_desired, R_d, e_R)
