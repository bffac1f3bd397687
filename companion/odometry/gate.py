"""What of an external odometry may reach PX4's EKF2 (pure; no I/O, no clock).

Refused, counted by reason and never forwarded:
- ``not_finite``: NaN or inf in the position, the quaternion or (when used) the twist;
- ``not_unit_quaternion``: |q| off 1 by more than ``quaternion_tolerance`` (a source
  normalises its quaternion; one that far off is a corrupt message, not a rounding);
- ``time_back``: a stamp at or before the last accepted one (a replay, a duplicate, a
  clock stepped back);
- ``jump``: a position more than ``max_jump_m`` from where the last accepted sample,
  carried on at its velocity, puts the body now.

A smaller jump beyond ``reset_jump_m`` is the source's own relocalisation (a loop closure,
a re-initialisation): accepted, and ``reset_counter`` counts it, so that PX4 resets its
position to it instead of fusing it as a measurement far from its state, and PX4's
ODOMETRY then carries the reset on to the app (the map moves with it,
app/transitions.follow_estimator_reset).

After a refused jump the reference stays the last accepted sample: an odometry that has
leapt beyond the bound stays refused (forwarding stops, PX4 dead-reckons, then fails over
as it is configured), for a vehicle is safer on PX4's failsafe than on a pose it cannot
check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.frames import rotation_from_quaternion
from .message import RosOdometry

REASONS = ("not_finite", "not_unit_quaternion", "time_back", "jump")


@dataclass(frozen=True)
class GateSettings:
    max_jump_m: float = 1.0
    reset_jump_m: float = 0.1
    quaternion_tolerance: float = 1e-3
    use_twist: bool = True


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    reason: str | None = None  # one of REASONS when refused
    detail: str = ""
    reset: bool = False  # accepted as the source's relocalisation
    jump_m: float = 0.0


@dataclass
class OdometryGate:
    settings: GateSettings
    reset_counter: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    accepted: int = 0
    _last: RosOdometry | None = None

    def check(self, s: RosOdometry) -> Verdict:
        verdict = self._verdict(s)
        if verdict.accepted:
            self.accepted += 1
            self._last = s
            if verdict.reset:
                self.reset_counter = (self.reset_counter + 1) % 256  # MAVLink's uint8
        else:
            self.refused[verdict.reason] += 1
        return verdict

    def _verdict(self, s: RosOdometry) -> Verdict:
        values = [s.position_enu_m, s.quaternion_xyzw]
        if self.settings.use_twist:
            values += [s.velocity_flu_m_s, s.rates_flu_rad_s]
        if not all(np.all(np.isfinite(v)) for v in values) or not math.isfinite(s.stamp_s):
            return Verdict(False, "not_finite", "NaN or inf in the pose or twist")
        norm = float(np.linalg.norm(s.quaternion_xyzw))
        if abs(norm - 1.0) > self.settings.quaternion_tolerance:
            return Verdict(False, "not_unit_quaternion", f"|q| = {norm:.6g}")
        last = self._last
        if last is None:
            return Verdict(True)
        dt = s.stamp_s - last.stamp_s
        if dt <= 0.0:
            return Verdict(False, "time_back", f"stamp {dt * 1e3:+.1f} ms from the last")
        jump = self._jump_m(last, s, dt)
        if jump > self.settings.max_jump_m:
            return Verdict(
                False, "jump", f"{jump:.2f} m from the last pose carried on "
                f"(bound {self.settings.max_jump_m:g} m)", jump_m=jump,
            )  # fmt: skip
        return Verdict(True, reset=jump > self.settings.reset_jump_m, jump_m=jump)

    def _jump_m(self, last: RosOdometry, s: RosOdometry, dt: float) -> float:
        """How far the position is from the last one carried on at its velocity (world)."""
        predicted = last.position_enu_m
        if self.settings.use_twist:
            x, y, z, w = last.quaternion_xyzw
            predicted = predicted + rotation_from_quaternion(w, x, y, z) @ (
                last.velocity_flu_m_s * dt
            )
        return float(np.linalg.norm(s.position_enu_m - predicted))
