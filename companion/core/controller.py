"""The geometric reference controller of the paper, eqs. (10a)-(10c) and (22).

Signs are derived for model (9) in NED, where hovering needs ``T = m g`` along ``-R e3``:

    f_d  = K_x e_x + K_v e_v + m g e3 - m a_d            (the force direction R_d e3 must take)
    T_d  = f_d . R e3                                     (10b; the printed leading minus is a slip)
    R_d  = [b1_d, b2_d, b3_d],  b3_d = f_d/|f_d|,  b2_d ~ b3_d x [cos yaw_d, sin yaw_d, 0]
    Omega = -k_R (1/2) (R_d^T R - R^T R_d)^v + R^T R_d Omega_d          (10a)
    tau   = k_T (T_d - T) + T_d'                                           (10c)

with ``e_x = x - x_d`` and ``e_v = v - v_d``. With a disturbance estimate ``d`` (the
acceleration model (9) does not explain, ``core.disturbance``: drag, wind), the model is
``v' = g e3 - (T/m) R e3 + d``: ``f_d`` takes ``- m (a_d - d)`` and the current
acceleration ``a`` includes ``d`` (taken constant over the tick).

Because the model is third order, the current acceleration ``a = g e3 - (T/m) R e3`` is
part of the state, so ``f_d'``, ``b3_d'``, ``Omega_d`` and ``T_d'`` are computed exactly
from the reference jerk, with no numerical differentiation. ``T_d'`` uses the attitude rate
this very law commands (the true rate is an input, not state).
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
    # Which NED axes of position_ned are tracked; e.g. (False, False, True) is an altitude hold
    # under horizontal velocity commands (untracked axes have e_x = 0 and e_x' = 0 exactly).
    position_axes: tuple[bool, bool, bool] = (True, True, True)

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
        axes = self.position_axes
        if len(axes) != 3 or not all(isinstance(a, bool) for a in axes):
            raise InvalidReferenceError(f"position_axes must be 3 booleans: {axes}")


@dataclass(frozen=True)
class ControlReference:
    """Output of the reference controller: ``u_ref`` of (22) and what it aimed at."""

    u_ref: np.ndarray  # [Omega_x, Omega_y, Omega_z] rad/s (FRD), tau N/s
    thrust_desired_n: float  # T_d of (10b)
    thrust_desired_rate_n_s: float  # T_d' in (10c)
    R_desired: np.ndarray
    omega_desired_rad_s: np.ndarray  # Omega_d: R_d' = R_d [Omega_d]x
    attitude_error: np.ndarray  # e_R of (10a)


Vec3 = tuple[float, float, float]


# Plain-float 3-vector helpers: numpy spends ~1 us of call overhead per op on 3-vectors, which
# would make this law cost more than the whole composite CBF.
def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _axpy(alpha: float, a: Vec3, b: Vec3) -> Vec3:
    """alpha * a + b"""
    return (alpha * a[0] + b[0], alpha * a[1] + b[1], alpha * a[2] + b[2])


def _scale(alpha: float, a: Vec3) -> Vec3:
    return (alpha * a[0], alpha * a[1], alpha * a[2])


def _vec(value: np.ndarray | None) -> Vec3:
    if value is None:
        return (0.0, 0.0, 0.0)
    x, y, z = value.tolist()
    return (x, y, z)


def reference_control(
    state: VehicleState,
    ref: Reference,
    gains: ControllerGains,
    mass: float,
    g: float,
    disturbance_ned: np.ndarray | None = None,
) -> ControlReference:
    """``u_ref`` of (22) for model (9) tracking ``ref`` (state and reference must be valid),
    cancelling the estimated acceleration disturbance ``disturbance_ned`` if given."""
    x, v = _vec(state.position_ned), _vec(state.velocity_ned)
    R = state.R_body_to_ned.tolist()
    T = state.thrust_n
    kx, kv = gains.K_x, gains.K_v
    re3 = (R[0][2], R[1][2], R[2][2])
    t_m = T / mass
    dist = _vec(disturbance_ned)
    a = (-t_m * re3[0] + dist[0], -t_m * re3[1] + dist[1], g - t_m * re3[2] + dist[2])
    a_d, j_d, v_d = _vec(ref.acceleration_ned), _vec(ref.jerk_ned), _vec(ref.velocity_ned)
    e_v = (v[0] - v_d[0], v[1] - v_d[1], v[2] - v_d[2])
    e_v_dot = (a[0] - a_d[0], a[1] - a_d[1], a[2] - a_d[2])
    if ref.position_ned is not None:
        x_d = _vec(ref.position_ned)
        m0, m1, m2 = (1.0 if tracked else 0.0 for tracked in ref.position_axes)
        e_x = (m0 * (x[0] - x_d[0]), m1 * (x[1] - x_d[1]), m2 * (x[2] - x_d[2]))
        e_x_dot = (m0 * e_v[0], m1 * e_v[1], m2 * e_v[2])
    else:
        e_x = e_x_dot = (0.0, 0.0, 0.0)

    mg = mass * g
    f_d = tuple(
        kx[i] * e_x[i] + kv[i] * e_v[i] + (mg if i == 2 else 0.0) - mass * (a_d[i] - dist[i])
        for i in range(3)
    )
    f_d_dot = tuple(kx[i] * e_x_dot[i] + kv[i] * e_v_dot[i] - mass * j_d[i] for i in range(3))
    thrust_desired = _dot(f_d, re3)

    f_norm = math.sqrt(_dot(f_d, f_d))
    if f_norm < gains.min_thrust_direction_n:
        # Free fall commanded: no direction to align with; keep the current one.
        b3: Vec3 = re3
        b3_dot: Vec3 = (0.0, 0.0, 0.0)
    else:
        b3 = _scale(1.0 / f_norm, f_d)
        b3_dot = _scale(1.0 / f_norm, _axpy(-_dot(b3, f_d_dot), b3, f_d_dot))

    R_np = state.R_body_to_ned
    yaw = ref.yaw_rad if ref.yaw_rad is not None else yaw_of(R_np)
    yaw_rate = ref.yaw_rate_rad_s if ref.yaw_rad is not None else 0.0
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    b1c = (cyaw, syaw, 0.0)
    b1c_dot = (-yaw_rate * syaw, yaw_rate * cyaw, 0.0)
    c = _cross(b3, b1c)
    c_norm = math.sqrt(_dot(c, c))
    if c_norm < 1e-6:
        # Thrust axis horizontal along the heading: take the heading from the current body x.
        c = _cross(b3, (R[0][0], R[1][0], R[2][0]))
        c_norm = max(math.sqrt(_dot(c, c)), 1e-12)
    b2 = _scale(1.0 / c_norm, c)
    c_dot = _axpy(1.0, _cross(b3_dot, b1c), _cross(b3, b1c_dot))
    b2_dot = _scale(1.0 / c_norm, _axpy(-_dot(b2, c_dot), b2, c_dot))
    b1 = _cross(b2, b3)
    b1_dot = _axpy(1.0, _cross(b2_dot, b3), _cross(b2, b3_dot))
    # R_d' = R_d [Omega_d]x  =>  b3' = Om_y b1 - Om_x b2,  b1' = Om_z b2 - Om_y b3.
    omega_d = (-_dot(b2, b3_dot), _dot(b1, b3_dot), _dot(b2, b1_dot))

    # M = R_d^T R (rows of R_d^T are b1, b2, b3); e_R = (1/2)(M - M^T)^v.
    cols = ((R[0][0], R[1][0], R[2][0]), (R[0][1], R[1][1], R[2][1]), re3)
    bd = (b1, b2, b3)
    M = [[_dot(bd[i], cols[j]) for j in range(3)] for i in range(3)]
    e_R = (0.5 * (M[2][1] - M[1][2]), 0.5 * (M[0][2] - M[2][0]), 0.5 * (M[1][0] - M[0][1]))
    # R^T R_d = M^T, so (R^T R_d Omega_d)_i = sum_k M[k][i] Omega_d[k].
    k_R = gains.k_R
    omega = tuple(
        -k_R * e_R[i] + M[0][i] * omega_d[0] + M[1][i] * omega_d[1] + M[2][i] * omega_d[2]
        for i in range(3)
    )

    # T_d' = f_d' . R e3 + f_d . R (Omega x e3), with Omega x e3 = (Om_y, -Om_x, 0).
    re3_dot = tuple(R[i][0] * omega[1] - R[i][1] * omega[0] for i in range(3))
    thrust_desired_dot = _dot(f_d_dot, re3) + _dot(f_d, re3_dot)
    tau = gains.k_T * (thrust_desired - T) + thrust_desired_dot
    return ControlReference(
        u_ref=np.array((omega[0], omega[1], omega[2], tau)),
        thrust_desired_n=thrust_desired,
        thrust_desired_rate_n_s=thrust_desired_dot,
        R_desired=np.array((b1, b2, b3)).T,
        omega_desired_rad_s=np.array(omega_d),
        attitude_error=np.array(e_R),
    )
