"""Velocity commands (operator, script) to controller references, with an altitude hold.

Horizontal: while a command is active only velocity is tracked (no position error, so no
wind-up when the filter holds the vehicle back at a wall); when it stops, the vehicle holds
where it was. Vertical: the hold altitude moves with the commanded climb rate, never more
than ``max_altitude_lead_m`` from the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.controller import Reference


@dataclass
class VelocityCommand:
    velocity_ned: np.ndarray  # m/s; z is the climb rate (negative = up)
    yaw_rate_rad_s: float
    received_s: float


class VelocityReference:
    def __init__(self, max_speed_m_s: float, max_altitude_lead_m: float = 1.0) -> None:
        self.max_speed = max_speed_m_s
        self.max_lead = max_altitude_lead_m
        self.anchor_ned: np.ndarray | None = None
        self.yaw_rad: float | None = None
        self.moving = False

    def reset(self, position_ned: np.ndarray, yaw_rad: float, altitude_ned_z: float | None) -> None:
        """Hold here (or at ``altitude_ned_z``) with the current heading."""
        self.anchor_ned = position_ned.copy()
        if altitude_ned_z is not None:
            self.anchor_ned[2] = altitude_ned_z
        self.yaw_rad = yaw_rad
        self.moving = False

    def update(
        self, position_ned: np.ndarray, command: VelocityCommand | None, dt_s: float
    ) -> Reference:
        if self.anchor_ned is None or self.yaw_rad is None:
            raise RuntimeError("VelocityReference.update before reset")
        if command is None or not np.any(command.velocity_ned):
            if self.moving:
                self.anchor_ned[:2] = position_ned[:2]
                self.moving = False
            return Reference(
                position_ned=self.anchor_ned.copy(), velocity_ned=np.zeros(3), yaw_rad=self.yaw_rad
            )
        v = np.asarray(command.velocity_ned, dtype=float).copy()
        speed = float(np.linalg.norm(v[:2]))
        if speed > self.max_speed:
            v[:2] *= self.max_speed / speed
        v[2] = float(np.clip(v[2], -self.max_speed, self.max_speed))
        self.moving = True
        self.anchor_ned[:2] = position_ned[:2]
        z = self.anchor_ned[2] + v[2] * dt_s
        self.anchor_ned[2] = float(
            np.clip(z, position_ned[2] - self.max_lead, position_ned[2] + self.max_lead)
        )
        self.yaw_rad += command.yaw_rate_rad_s * dt_s
        return Reference(
            position_ned=self.anchor_ned.copy(),
            velocity_ned=v,
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=command.yaw_rate_rad_s,
            position_axes=(False, False, True),
        )
