"""The state the next command will act on: model (9) flown through the commands in flight.

The paper's model (9) takes the body rates and the thrust rate, ``u = [Omega, tau]``, as
acting at once. A real autopilot does not: PX4's rate loop and the motors put a dead time and
a lag between a setpoint and the body's rates (on PX4 SITL's SIH a first-order lag of 0.04 s
after 0.05 s of dead time, docs/px4.md, "Flying PX4"; a real airframe has 20-100 ms). A filter that
decides on the state *now* decides too late by that much: the command it sends acts on a
state that has already moved on with the commands still in flight, and its braking comes that
much late. Against SIH this showed as a 1-2 Hz attitude oscillation in hover and constraints
that stayed violated for seconds with the QP solved every tick.

Approximating the actuation as a dead time ``L`` (the lag plus the dead time), the body's
rates over ``[t, t + L)`` are the commands sent over ``[t - L, t)``, which are known. So the
state at ``t + L``, when the command decided now takes effect, is (predictor feedback for
input delays)

    X(t + L) = Phi(X(t); u(t - L), ..., u(t - dt)),

model (9) flown through each command in flight for the time it was held: the attitude and
the thrust exactly (``R exp([Omega h]x)``, ``T + tau h``), position and velocity with the
trapezoidal rule between the accelerations (9b) at either end of each hold (over holds of
about 10 ms, within a millimetre of ``model.propagate``'s RK4 at a sixth of its cost: this
runs every tick). The reference controller and the QP then work on ``X(t + L)``: the CBF conditions
(16) and (19) hold for the delayed system exactly as they do for (9) when the dead time is
``L``, and approximately when part of it is a first-order lag. ``L = 0`` is the paper's
model unchanged.

The rate loop's lag (``rate_lag_s`` = tau > 0). With a dead time ``d`` and then a first-order
lag, ``L = d + tau / 2`` (what ``companion actuation-lag`` recommends), the body's rates are
not the commands of ``L`` ago but their lagged response: ``w' = (u(t - d) - w) / tau`` from
the rates PX4 measured (ODOMETRY's angular velocity), so over a hold ``h`` of a command ``u``
the body turns by ``u h + (w - u) tau (1 - e^(-h / tau))`` and ``w`` relaxes to
``u + (w - u) e^(-h / tau)``. Flown to ``t + L`` like this, the window needs the commands
over ``[t - d, t + tau / 2)``; the last ``tau / 2`` of it is still to be decided and is taken as
the newest command held. ``tau -> 0`` is the dead time above exactly. Why: with the rates
taken as the commands, the prediction of the attitude was off by what the lag had not yet
flown, most of all when the answers alternate; replayed in the forest, the attitude the
vehicle reached cost h1 more than the QP's whole gain.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .model import VehicleState


class CommandsInFlight:
    """The commands sent in the last ``lag_s`` seconds, with the times they went out."""

    def __init__(self, lag_s: float, rate_lag_s: float = 0.0) -> None:
        if not 0.0 <= lag_s <= 0.5:
            raise ValueError(f"actuation lag must lie in [0, 0.5] s, got {lag_s}")
        if not 0.0 <= rate_lag_s <= 2.0 * lag_s:
            raise ValueError(
                f"rate lag must lie in [0, 2 x actuation lag] = [0, {2.0 * lag_s:g}] s "
                f"(the dead time is L - tau / 2 >= 0), got {rate_lag_s}"
            )
        self.lag_s = lag_s
        self.rate_lag_s = rate_lag_s
        self.dead_time_s = lag_s - 0.5 * rate_lag_s
        self._sent: deque[tuple[float, tuple[float, ...]]] = deque()

    def clear(self) -> None:
        """Nothing of ours in flight (PX4 flies, or a new hand-over)."""
        self._sent.clear()

    def sent(self, u: np.ndarray, at_s: float) -> None:
        """``u`` went out at ``at_s``; it is held until the next one."""
        if self.lag_s > 0.0:
            self._sent.append((float(at_s), tuple(float(x) for x in u)))

    def predict(
        self,
        state: VehicleState,
        now_s: float,
        mass: float,
        g: float,
        disturbance_ned: np.ndarray | None = None,
        rates_frd_rad_s: np.ndarray | None = None,
    ) -> VehicleState:
        """``X(now + L)``: ``state`` (at ``now_s``) flown through the commands in flight,
        each over the part of its hold that lies in ``[now - L, now)``; with the acceleration
        disturbance the controller cancels (drag, wind: ``core/disturbance.py``) added to
        (9b), or the prediction's velocity is off by ``d L`` (SIH's drag: 0.07 m/s at 1 m/s).
        With a rate lag, ``rates_frd_rad_s`` are the body's measured rates at ``now_s``
        (None: taken as the command then acting)."""
        if not self._sent:
            return state
        holds = self._holds(now_s)
        if not holds:
            return state
        tau = self.rate_lag_s
        w = list(holds[0][1][:3]) if rates_frd_rad_s is None else list(map(float, rates_frd_rad_s))
        # Plain floats, not numpy: a handful of 3-vectors every tick (numpy's per-call cost
        # would be most of it). P is the body's rotation since now, R(t) = R0 P(t).
        R0 = state.R_body_to_ned.tolist()
        x, v = state.position_ned.tolist(), state.velocity_ned.tolist()
        T = state.thrust_n
        d = (0.0, 0.0, 0.0) if disturbance_ned is None else tuple(map(float, disturbance_ned))
        P = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        a0 = _acceleration(R0, P, T / mass, g, d)
        for h, u in holds:
            if tau > 0.0:  # the body turns by the lagged rates, which relax towards u
                decay = math.exp(-h / tau)
                gain = tau * (1.0 - decay)
                turn = [u[k] * h + (w[k] - u[k]) * gain for k in range(3)]
                w = [u[k] + (w[k] - u[k]) * decay for k in range(3)]
            else:
                turn = [u[0] * h, u[1] * h, u[2] * h]
            P = _times_exp(P, *turn)
            T = T + u[3] * h
            a1 = _acceleration(R0, P, T / mass, g, d)
            for k in range(3):
                x[k] += h * v[k] + (h * h / 6.0) * (2.0 * a0[k] + a1[k])
                v[k] += 0.5 * h * (a0[k] + a1[k])
            a0 = a1
        R = state.R_body_to_ned @ np.array(P)
        return VehicleState(np.array(x), np.array(v), R, T)

    def _holds(self, now_s: float) -> list[tuple[float, tuple[float, ...]]]:
        """``(duration, u)`` in the order they act from now on: each command over the part of
        its hold in ``[now - d, now)`` (d the dead time), then the newest one held for the
        ``L - d`` still to be decided (0 without a rate lag)."""
        start = now_s - self.dead_time_s
        # Forget what acted entirely before the window (keep the one holding at its start).
        while len(self._sent) > 1 and self._sent[1][0] <= start:
            self._sent.popleft()
        sent = list(self._sent)
        holds = []
        for i, (at_s, u) in enumerate(sent):
            until = sent[i + 1][0] if i + 1 < len(sent) else now_s
            h = min(until, now_s) - max(at_s, start)
            if h > 0.0:
                holds.append((h, u))
        if self.lag_s > self.dead_time_s:
            holds.append((self.lag_s - self.dead_time_s, sent[-1][1]))
        return holds


def _acceleration(R0, P, t_m: float, g: float, d) -> tuple[float, float, float]:
    """Eq. (9b) plus the disturbance, with R e3 = R0 (P e3)."""
    c0, c1, c2 = P[0][2], P[1][2], P[2][2]
    b3 = [R0[r][0] * c0 + R0[r][1] * c1 + R0[r][2] * c2 for r in range(3)]
    return (d[0] - t_m * b3[0], d[1] - t_m * b3[1], g + d[2] - t_m * b3[2])


def _times_exp(P, wx: float, wy: float, wz: float):
    """``P exp([w]x)`` by Rodrigues' formula (``frames.exp_so3``), unrolled on plain floats:
    ``exp([w]x) = I + a [w]x + b (w w^T - |w|^2 I)``."""
    t2 = wx * wx + wy * wy + wz * wz
    if t2 < 1e-16:
        a, b = 1.0, 0.5  # sin(t)/t and (1 - cos t)/t^2 at t -> 0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    e00, e11, e22 = 1.0 + b * (wx * wx - t2), 1.0 + b * (wy * wy - t2), 1.0 + b * (wz * wz - t2)
    bxy, bxz, byz = b * wx * wy, b * wx * wz, b * wy * wz
    e01, e10 = bxy - a * wz, bxy + a * wz
    e02, e20 = bxz + a * wy, bxz - a * wy
    e12, e21 = byz - a * wx, byz + a * wx
    out = []
    for p0, p1, p2 in P:
        out.append(
            [
                p0 * e00 + p1 * e10 + p2 * e20,
                p0 * e01 + p1 * e11 + p2 * e21,
                p0 * e02 + p1 * e12 + p2 * e22,
            ]
        )
    return out
