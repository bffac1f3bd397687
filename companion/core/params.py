"""Typed, validated parameters of the safety core (SI units throughout).

Defaults are the paper's Table II and its vehicle (2.58 kg). Every dataclass checks its own
invariants on construction and raises :class:`ParameterError`, which names the field and the
value, so that the config layer can point at the offending YAML key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


class ParameterError(ValueError):
    """A parameter has an impossible value. ``field`` is the dataclass field name."""

    def __init__(self, field_name: str, value: Any, reason: str) -> None:
        super().__init__(f"{field_name} = {value!r}: {reason}")
        self.field = field_name
        self.value = value
        self.reason = reason


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(name, value, "must be a finite number")


def _non_negative(name: str, value: float) -> None:
    _finite(name, value)
    if value < 0.0:
        raise ParameterError(name, value, "must be >= 0")


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    if value <= 0.0:
        raise ParameterError(name, value, "must be > 0")


def _negative(name: str, value: float) -> None:
    _finite(name, value)
    if value >= 0.0:
        raise ParameterError(name, value, "must be < 0 (a pole of the exponential CBF chain)")


def _vector(name: str, value: tuple[float, ...], length: int, positive: bool) -> None:
    if not isinstance(value, tuple) or len(value) != length:
        raise ParameterError(name, value, f"must be a sequence of {length} numbers")
    for i, item in enumerate(value):
        (_positive if positive else _finite)(f"{name}[{i}]", item)


@dataclass(frozen=True)
class CBFParams:
    """Parameters of the composite collision CBF h1, eqs. (13)-(15).

    mass [kg], g [m/s^2], eps [m] (safety radius of (11)/(13)), p0, p1 < 0 (poles of (14)),
    gamma > 0 (tanh saturation of (15)), kappa > 0 (softmin sharpness of (15)).
    delta_v >= 0 [m/s], delta_a >= 0 [m/s^2]: how fast every obstacle may appear to approach
    and accelerate towards the vehicle (estimate drift, model error; ``core/cbf.py``); 0 is
    the paper's static obstacles.
    sectors: 1 (the paper's single h1) or 6 (one composite per face of the NED cube around
    the vehicle, each a row of the QP: ``core/cbf.py``, ``sector_cbfs``).
    """

    mass: float = 2.58
    g: float = 9.81
    eps: float = 0.5
    p0: float = -3.0
    p1: float = -2.0
    gamma: float = 40.0
    kappa: float = 20.0
    delta_v: float = 0.0
    delta_a: float = 0.0
    sectors: int = 1

    def __post_init__(self) -> None:
        _positive("mass", self.mass)
        _positive("g", self.g)
        _positive("eps", self.eps)
        _negative("p0", self.p0)
        _negative("p1", self.p1)
        _positive("gamma", self.gamma)
        _positive("kappa", self.kappa)
        _non_negative("delta_v", self.delta_v)
        _non_negative("delta_a", self.delta_a)
        if self.sectors not in (1, 6) or isinstance(self.sectors, bool):
            raise ParameterError("sectors", self.sectors, "must be 1 (the paper's h1) or 6")


@dataclass(frozen=True)
class FilterParams:
    """Parameters of the safety-filter QP (23) beyond the CBF itself.

    alpha1 > 0: class-K gain of the collision condition (16).
    alpha1_recovery >= alpha1, or None (= alpha1, the paper's linear class-K function): the
        class-K function's slope of (16) below ``recovery_below_h1`` <= 0 (beyond the paper,
        ``core/filter.py``, "Recovery").
    alpha2 > 0, eps_T_n >= 0: thrust barrier h2 = T - eps_T of (18)-(19).
    weights: diagonal of P in (23) for u = [Omega_x, Omega_y, Omega_z, tau]; a weight of 1 on a
        body rate of 1 rad/s costs as much as sqrt(1/w_tau) N/s of thrust rate.
    rate_limit_rad_s: optional symmetric box |Omega_i| <= limit_i (beyond the paper).
    thrust_limits_n: optional (T_min, T_max) on the next commanded thrust T + tau*dt.
    constraint_tolerance: the returned input satisfies every kept constraint to this margin.
    max_qp_iterations >= 25: OSQP's limit per solve (a step may solve several times, per the
        relaxation order); a solve stopped there is repaired onto its rows or, failing that,
        the next relaxation is tried (``core/filter.py``, "Iterations").
    smoothing >= 0: beyond the paper, the QP's cost also weighs the change from the last
        answer, ``smoothing (u - u_prev)^T P (u - u_prev)`` (``core/filter.py``); 0 is (23).
    max_rate_rad_s: optional roll and pitch rate authority (beyond the paper): no answer
        beyond it (or beyond the reference's own rates) while the collision rows can be met
        within it, the least critical sectors given up first (``core/filter.py``).
    """

    alpha1: float = 1.0
    alpha1_recovery: float | None = None
    recovery_below_h1: float = 0.0
    alpha2: float = 5.0
    eps_T_n: float = 7.5
    weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 0.0025)
    rate_limit_rad_s: tuple[float, float, float] | None = None
    thrust_limits_n: tuple[float, float] | None = None
    constraint_tolerance: float = 1e-6
    max_qp_iterations: int = 1000
    smoothing: float = 0.0
    max_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        _positive("alpha1", self.alpha1)
        if self.alpha1_recovery is not None:
            _finite("alpha1_recovery", self.alpha1_recovery)
            if self.alpha1_recovery < self.alpha1:
                raise ParameterError(
                    "alpha1_recovery", self.alpha1_recovery, "must be >= alpha1 (or null)"
                )
        _finite("recovery_below_h1", self.recovery_below_h1)
        if self.recovery_below_h1 > 0.0:
            raise ParameterError("recovery_below_h1", self.recovery_below_h1, "must be <= 0")
        _positive("alpha2", self.alpha2)
        _finite("eps_T_n", self.eps_T_n)
        if self.eps_T_n < 0.0:
            raise ParameterError("eps_T_n", self.eps_T_n, "must be >= 0 (thrust cannot be < 0)")
        _vector("weights", self.weights, 4, positive=True)
        if self.rate_limit_rad_s is not None:
            _vector("rate_limit_rad_s", self.rate_limit_rad_s, 3, positive=True)
        if self.thrust_limits_n is not None:
            _vector("thrust_limits_n", self.thrust_limits_n, 2, positive=False)
            t_min, t_max = self.thrust_limits_n
            if t_min < 0.0 or t_max <= t_min:
                raise ParameterError(
                    "thrust_limits_n", self.thrust_limits_n, "must satisfy 0 <= T_min < T_max"
                )
        _non_negative("smoothing", self.smoothing)
        if self.max_rate_rad_s is not None:
            _positive("max_rate_rad_s", self.max_rate_rad_s)
        _positive("constraint_tolerance", self.constraint_tolerance)
        if self.constraint_tolerance > 1e-3:
            raise ParameterError(
                "constraint_tolerance", self.constraint_tolerance, "must be <= 1e-3"
            )
        if isinstance(self.max_qp_iterations, bool) or not isinstance(self.max_qp_iterations, int):
            raise ParameterError("max_qp_iterations", self.max_qp_iterations, "must be an int")
        if self.max_qp_iterations < 25:
            raise ParameterError("max_qp_iterations", self.max_qp_iterations, "must be >= 25")


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the geometric reference controller (10a)-(10c).

    K_x [N/m] and K_v [N s/m] per NED axis, k_R [1/s] attitude gain, k_T [1/s] thrust gain.
    """

    K_x: tuple[float, float, float] = (7.0, 7.0, 10.0)
    K_v: tuple[float, float, float] = (7.5, 7.5, 9.0)
    k_R: float = 6.0
    k_T: float = 15.0
    min_thrust_direction_n: float = field(default=1e-3)

    def __post_init__(self) -> None:
        # A zero gain leaves an axis unflown: (10a) would not hold position or damp velocity.
        _vector("K_x", self.K_x, 3, positive=True)
        _vector("K_v", self.K_v, 3, positive=True)
        _positive("k_R", self.k_R)
        _positive("k_T", self.k_T)
        _positive("min_thrust_direction_n", self.min_thrust_direction_n)
