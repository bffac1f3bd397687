"""The third-order quadrotor model of the paper, eq. (9), in NED/FRD.

    x' = v,  v' = g e3 - (T/m) R e3,  R' = R [Omega]x,  T' = tau,       u = [Omega; tau].

The flat state vector used by :func:`drift` and :func:`input_matrix` is
``X = [x (3), v (3), R row-major (9), T (1)]`` (16 entries), so that ``X' = f(X) + g(X) u``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import E3, exp_so3, hat

STATE_SIZE = 16
INPUT_SIZE = 4

# A state this far from the origin or this fast is a corrupted estimate, not a flight.
MAX_ABS_POSITION_M = 1.0e6
MAX_ABS_VELOCITY_M_S = 1.0e3
MAX_ABS_THRUST_N = 1.0e5
MAX_ORTHONORMALITY_ERROR = 1.0e-3


class InvalidStateError(ValueError):
    """The vehicle state handed to the core is non-finite or physically meaningless.

    The core refuses to compute on it; the caller must treat this as a fault (hold/brake).
    """


@dataclass(frozen=True)
class VehicleState:
    """State of model (9): position and velocity in NED [m, m/s], body-to-NED ``R``, thrust [N]."""

    position_ned: np.ndarray
    velocity_ned: np.ndarray
    R_body_to_ned: np.ndarray
    thrust_n: float

    @staticmethod
    def create(
        position_ned: object, velocity_ned: object, R_body_to_ned: object, thrust_n: float
    ) -> VehicleState:
        """Build a validated state; raises :class:`InvalidStateError` on bad input."""
        x = _as_vector3("position_ned", position_ned)
        v = _as_vector3("velocity_ned", velocity_ned)
        try:
            R = np.array(R_body_to_ned, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidStateError(f"R_body_to_ned is not numeric: {exc}") from None
        if R.shape != (3, 3):
            raise InvalidStateError(f"R_body_to_ned must be 3x3, got shape {R.shape}")
        state = VehicleState(x, v, R, float(thrust_n))
        state.validate()
        return state

    def validate(self) -> None:
        """Raise :class:`InvalidStateError` unless the state is finite and plausible."""
        validate_state(self.position_ned, self.velocity_ned, self.R_body_to_ned, self.thrust_n)


def _as_vector3(name: str, value: object) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidStateError(f"{name} is not numeric: {exc}") from None
    if arr.shape != (3,):
        raise InvalidStateError(f"{name} must have 3 entries, got {arr.size}")
    return arr


def validate_state(x: np.ndarray, v: np.ndarray, R: np.ndarray, T: float) -> None:
    """Check that ``(x, v, R, T)`` is a finite, plausible state of model (9).

    Runs every tick, so the common case is three reductions; NaN fails every comparison and
    sends the check down the slow path that names what is wrong.
    """
    if np.shape(x) != (3,) or np.shape(v) != (3,) or np.shape(R) != (3, 3):
        raise InvalidStateError(
            f"state shapes must be (3,), (3,), (3, 3); got {np.shape(x)}, {np.shape(v)}, "
            f"{np.shape(R)}"
        )
    (x0, x1, x2), (v0, v1, v2) = x.tolist(), v.tolist()
    x_sq = x0 * x0 + x1 * x1 + x2 * x2
    v_sq = v0 * v0 + v1 * v1 + v2 * v2
    c0, c1, c2 = R.T.tolist()  # columns of R; R^T R = I means orthonormal columns
    # A sum, not max(): NaN must propagate (max(0.1, nan) is 0.1).
    err = sum(
        (
            abs(c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2] - 1.0),
            abs(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2] - 1.0),
            abs(c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2] - 1.0),
            abs(c0[0] * c1[0] + c0[1] * c1[1] + c0[2] * c1[2]),
            abs(c0[0] * c2[0] + c0[1] * c2[1] + c0[2] * c2[2]),
            abs(c1[0] * c2[0] + c1[1] * c2[1] + c1[2] * c2[2]),
        )
    )
    if (
        x_sq <= MAX_ABS_POSITION_M**2
        and v_sq <= MAX_ABS_VELOCITY_M_S**2
        and abs(T) <= MAX_ABS_THRUST_N
        and err <= MAX_ORTHONORMALITY_ERROR
    ):
        return
    if not (np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(R).all()):
        raise InvalidStateError(f"non-finite state: position={x}, velocity={v}, R={R.tolist()}")
    if not math.isfinite(T):
        raise InvalidStateError(f"non-finite thrust: {T}")
    if x_sq > MAX_ABS_POSITION_M**2:
        raise InvalidStateError(f"position {x} is beyond {MAX_ABS_POSITION_M:g} m")
    if v_sq > MAX_ABS_VELOCITY_M_S**2:
        raise InvalidStateError(f"velocity {v} is beyond {MAX_ABS_VELOCITY_M_S:g} m/s")
    if abs(T) > MAX_ABS_THRUST_N:
        raise InvalidStateError(f"thrust {T} N is beyond {MAX_ABS_THRUST_N:g} N")
    raise InvalidStateError(f"R is not a rotation (sum |R^T R - I| = {err:.3g})")


def acceleration_ned(R: np.ndarray, thrust_n: float, mass: float, g: float) -> np.ndarray:
    """Eq. (9b): ``a = g e3 - (T/m) R e3`` [m/s^2, NED]."""
    return g * E3 - (thrust_n / mass) * R[:, 2]


def to_vector(state: VehicleState) -> np.ndarray:
    """Flatten a state into ``X = [x, v, vec(R) row-major, T]``."""
    return np.concatenate(
        (state.position_ned, state.velocity_ned, state.R_body_to_ned.reshape(9), [state.thrust_n])
    )


def from_vector(X: np.ndarray) -> VehicleState:
    """Inverse of :func:`to_vector` (no validation)."""
    return VehicleState(X[0:3].copy(), X[3:6].copy(), X[6:15].reshape(3, 3).copy(), float(X[15]))


def drift(X: np.ndarray, mass: float, g: float) -> np.ndarray:
    """``f(X)`` of (9): the state derivative with ``u = 0``."""
    R = X[6:15].reshape(3, 3)
    out = np.zeros(STATE_SIZE)
    out[0:3] = X[3:6]
    out[3:6] = acceleration_ned(R, float(X[15]), mass, g)
    return out


def input_matrix(X: np.ndarray) -> np.ndarray:
    """``g(X)`` of (9), shape (16, 4): ``R' = R [Omega]x`` is linear in Omega, ``T' = tau``."""
    R = X[6:15].reshape(3, 3)
    G = np.zeros((STATE_SIZE, INPUT_SIZE))
    for k in range(3):
        basis = np.zeros(3)
        basis[k] = 1.0
        G[6:15, k] = (R @ hat(basis)).reshape(9)
    G[15, 3] = 1.0
    return G


def state_derivative(X: np.ndarray, u: np.ndarray, mass: float, g: float) -> np.ndarray:
    """``X' = f(X) + g(X) u`` of (9)."""
    return drift(X, mass, g) + input_matrix(X) @ np.asarray(u, dtype=np.float64)


def propagate(
    state: VehicleState, u: np.ndarray, dt_s: float, mass: float, g: float
) -> VehicleState:
    """Integrate (9) over ``dt_s`` with ``u`` held constant (zero-order hold).

    Attitude and thrust are integrated exactly (``R exp([Omega dt]x)``, ``T + tau dt``), so R
    stays on SO(3); position and velocity use classical RK4 along that exact attitude path.
    Negative ``dt_s`` integrates backwards.
    """
    omega = np.asarray(u[:3], dtype=np.float64)
    tau = float(u[3])
    R0, T0 = state.R_body_to_ned, state.thrust_n

    def accel(t: float) -> np.ndarray:
        return acceleration_ned(R0 @ exp_so3(omega * t), T0 + tau * t, mass, g)

    x0, v0 = state.position_ned, state.velocity_ned
    h = dt_s
    a_mid = accel(0.5 * h)
    k1x, k1v = v0, accel(0.0)
    k2x, k2v = v0 + 0.5 * h * k1v, a_mid
    k3x, k3v = v0 + 0.5 * h * k2v, a_mid
    k4x, k4v = v0 + h * k3v, accel(h)
    x1 = x0 + (h / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    v1 = v0 + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return VehicleState(x1, v1, R0 @ exp_so3(omega * h), T0 + tau * h)
