"""Thrust at the PX4 boundary (paper, Sec. V-B): T_est, the command T_est + tau dt, and the
hover-thrust model that turns newtons into PX4's normalised thrust 0..1.

PX4 takes a normalised collective thrust; the core thinks in newtons. The map is the linear
hover-thrust model ``throttle = hover_throttle * T / (m g)``. ``hover_throttle`` comes from the
config and may be refined online: in steady flight the measured vertical acceleration says how
much thrust a throttle value really gives (the paper's adaptive thrust estimate plays this role).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ThrustCommand:
    thrust_n: float  # T_est + tau dt, what the core asked for
    throttle: float  # what PX4 gets, 0..1
    saturated: bool


class ThrustInterface:
    """T_est (low-passed commands), command integration and normalisation, with adaptation."""

    def __init__(
        self,
        mass_kg: float,
        g: float,
        hover_throttle: float,
        estimate_time_constant_s: float = 0.05,
        adapt_time_constant_s: float | None = 4.0,
        hover_throttle_bounds: tuple[float, float] = (0.1, 0.9),
        learn_time_constant_s: float = 0.3,
        learn_duration_s: float = 2.0,
    ) -> None:
        if not 0.0 < hover_throttle < 1.0:
            raise ValueError(f"hover_throttle must be in (0, 1), got {hover_throttle}")
        self.mass_kg = mass_kg
        self.g = g
        self.hover_throttle = hover_throttle
        self.tau_est_s = estimate_time_constant_s
        self.tau_adapt_s = adapt_time_constant_s
        self.bounds = hover_throttle_bounds
        self.learn_tau_s = learn_time_constant_s
        self.learn_duration_s = learn_duration_s
        self.thrust_estimate_n = mass_kg * g
        self.adapted_s = 0.0  # steady-flight time adapted since the app last took over
        self.px4_observed_s = 0.0  # time learnt from PX4's own thrust (observe_px4)

    def reset(self, thrust_n: float | None = None) -> None:
        """Start T_est from ``thrust_n`` (default: hover) when the app takes over."""
        self.thrust_estimate_n = self.mass_kg * self.g if thrust_n is None else thrust_n
        self.adapted_s = 0.0

    @property
    def learning(self) -> bool:
        """Right after the hand-over the hover throttle is learnt fast (see ``adapt``)."""
        return self.tau_adapt_s is not None and self.adapted_s < self.learn_duration_s

    def acceleration_error_bound_m_s2(self, initial_error: float) -> float:
        """A bound on the error of model (9)'s acceleration while the hover throttle is learnt.

        With the starting hover throttle off by at most ``initial_error`` (relative), the
        thrust the model believes is off by that share of the hover thrust, ``g e0`` in
        acceleration. The learning is a first-order filter of the measured error, so
        ``|e(t)| <= e0 exp(-t / tau_learn)`` once the vertical acceleration is measured; the
        bound is that, and 0 once the learning phase is over (the slow adaptation then holds
        the hover throttle within what the controller's feedback absorbs).
        """
        if not self.learning:
            return 0.0
        return self.g * initial_error * math.exp(-self.adapted_s / self.learn_tau_s)

    def throttle_of(self, thrust_n: float) -> tuple[float, bool]:
        raw = self.hover_throttle * thrust_n / (self.mass_kg * self.g)
        clipped = min(max(raw, 0.0), 1.0)
        return clipped, clipped != raw

    def command(self, tau_n_s: float, dt_s: float) -> ThrustCommand:
        """The thrust sent this tick, and T_est's update toward it.

        T_est is the previous commands low-passed (the paper, Sec. V), i.e. a first-order
        model of how thrust follows a command. Sent as it is, ``T_est + tau dt`` makes that
        modelled thrust move by only ``a tau dt`` per tick (a = dt / time constant): at
        100 Hz with 0.05 s, a fifth of the thrust rate the filter asked for, so the barrier's
        braking in thrust came five times too slowly (the forest scenario flew into the
        canopy). The command leads by ``tau dt / a`` instead, so that the modelled thrust
        rate is exactly tau, as model (9) assumes; with a time constant of one tick or less
        this is ``T_est + tau dt``.
        """
        a = min(dt_s / self.tau_est_s, 1.0)
        thrust = self.thrust_estimate_n + tau_n_s * dt_s / a
        throttle, saturated = self.throttle_of(thrust)
        # What PX4 can actually deliver is the clipped command: estimate from that.
        delivered = throttle * self.mass_kg * self.g / self.hover_throttle
        self.thrust_estimate_n += a * (delivered - self.thrust_estimate_n)
        return ThrustCommand(thrust, throttle, saturated)

    def _measured_hover(self, throttle: float, accel_down_m_s2: float, r33: float) -> float | None:
        """The hover throttle one sample says: the thrust that flew is ``m (g - a_z) / r33``,
        and the throttle that produced it scales to hover (None when the sample says
        nothing: tilted, idle, or falling)."""
        if r33 < 0.7 or throttle <= 0.02:
            return None
        thrust_true = self.mass_kg * (self.g - accel_down_m_s2) / r33
        if thrust_true <= 0.2 * self.mass_kg * self.g or not math.isfinite(thrust_true):
            return None
        return throttle * self.mass_kg * self.g / thrust_true

    def observe_px4(self, throttle: float, accel_down_m_s2: float, r33: float, dt_s: float):
        """Learn the hover throttle from what PX4 itself commands while it flies the vehicle
        (ATTITUDE_TARGET's thrust in its takeoff and Hold): the hand-over then starts from
        the hover PX4 held rather than from MPC_THR_HOVER. Fast (``learn_time_constant_s``);
        the learning after the hand-over still runs."""
        measured = self._measured_hover(throttle, accel_down_m_s2, r33)
        if self.tau_adapt_s is None or measured is None:
            return
        self._learn_towards(measured, self.learn_tau_s, dt_s)
        self.px4_observed_s += dt_s

    def _learn_towards(self, measured: float, tau_s: float, dt_s: float) -> None:
        """One first-order step of hover_throttle towards ``measured``, within the bounds."""
        a = min(dt_s / tau_s, 1.0)
        lo, hi = self.bounds
        self.hover_throttle = min(
            max(self.hover_throttle + a * (measured - self.hover_throttle), lo), hi
        )

    def adapt(self, throttle: float, accel_down_m_s2: float, r33: float, dt_s: float) -> None:
        """Refine hover_throttle from one steady-flight sample.

        ``accel_down_m_s2``: measured NED vertical acceleration; ``r33``: R[2, 2] (cos tilt).
        The thrust that flew is ``m (g - a_z) / r33``; the throttle that produced it says what
        the hover throttle really is.
        """
        if self.tau_adapt_s is None:
            return
        measured = self._measured_hover(throttle, accel_down_m_s2, r33)
        if measured is None:
            return
        # The first seconds after the hand-over learn fast: PX4's MPC_THR_HOVER (or the
        # config's guess) may be 20% off the vehicle flown, and 20% of the hover thrust is
        # 2 m/s^2 that the barrier's model does not know (a 0.65 m climb right after the
        # hand-over at 4 s). Then slowly, so that noise and manoeuvres do not move it.
        tau = self.learn_tau_s if self.learning else self.tau_adapt_s
        self.adapted_s += dt_s
        self._learn_towards(measured, tau, dt_s)
