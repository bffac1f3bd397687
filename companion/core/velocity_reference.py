"""Velocity commands (operator, script) to smooth controller references, with an altitude hold.

The command is a step; the reference is not. ``SmoothVelocity`` follows it with the
acceleration and the jerk limited, so that a stick slammed to one side (or a lost link that
drops the command to zero) becomes a reference the vehicle can fly, and the controller's
feedforward (acceleration) is consistent with it.

Horizontal: while the vehicle moves only velocity is tracked (no position error, so no
wind-up when the filter holds the vehicle back at a wall); when the command stops and the
smoothed velocity has come to rest, the vehicle holds where it is. Vertical: the hold
altitude moves with the smoothed climb rate, never more than ``max_altitude_lead_m`` from
the vehicle. A hand-over may come with a goal altitude (PX4's takeoff ends within
NAV_MC_ALT_RAD of the one asked): the hold altitude then climbs to it at ``climb_m_s``,
until it is reached or the operator commands a climb or descent of their own.

Every teleop source (the operator channel, Zenoh teleop, the joystick, a script) passes
through ``VelocityReference.update``: it is the one place where the horizontal speed, the
climb, the descent and the yaw rate are limited, and where a command that is not finite is
refused (a hover). A source's own checks come first, but none is relied on: the operator
channel once sent 1e6 rad/s of yaw to PX4 (issue 13, item 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .controller import Reference

AT_REST_M_S = 0.005  # below this the velocity reference snaps to 0 and the hold takes over


@dataclass
class VelocityCommand:
    velocity_ned: np.ndarray  # m/s; z is the climb rate (negative = up)
    yaw_rate_rad_s: float
    received_s: float


def _finite_command(command: VelocityCommand) -> bool:
    v = np.asarray(command.velocity_ned, dtype=float)
    return v.shape == (3,) and bool(np.isfinite(v).all()) and math.isfinite(command.yaw_rate_rad_s)


def _clip_norm(x: np.ndarray, limit: float) -> np.ndarray:
    n = math.hypot(*x.tolist())  # not np.linalg.norm: a tick calls this often, on 2-3 floats
    return x if n <= limit else x * (limit / n)


class SmoothVelocity:
    """A velocity that follows a target with |a| <= max_accel and |da/dt| <= max_jerk."""

    def __init__(
        self, max_accel_m_s2: float, max_jerk_m_s3: float, time_constant_s: float = 0.35
    ) -> None:
        if min(max_accel_m_s2, max_jerk_m_s3, time_constant_s) <= 0:
            raise ValueError("smoothing limits and time constant must be > 0")
        self.max_accel = max_accel_m_s2
        self.max_jerk = max_jerk_m_s3
        self.tau = time_constant_s
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)

    def reset(self) -> None:
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)

    def step(self, target_ned: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        wanted = _clip_norm((target_ned - self.velocity) / self.tau, self.max_accel)
        self.acceleration = self.acceleration + _clip_norm(
            wanted - self.acceleration, self.max_jerk * dt_s
        )
        self.velocity = self.velocity + self.acceleration * dt_s
        return self.velocity.copy(), self.acceleration.copy()


class VelocityReference:
    def __init__(
        self,
        max_speed_m_s: float,
        max_altitude_lead_m: float = 1.0,
        max_accel_m_s2: float = 2.0,
        max_jerk_m_s3: float = 6.0,
        max_descent_m_s: float | None = None,
        max_yaw_rate_rad_s: float = 2.0,
    ) -> None:
        self.max_speed = max_speed_m_s
        self.max_yaw_rate = max_yaw_rate_rad_s
        # PX4's MPC_Z_VEL_MAX_DN: descending is limited apart (default: as fast as anything)
        self.max_descent = max_speed_m_s if max_descent_m_s is None else max_descent_m_s
        self.max_lead = max_altitude_lead_m
        self.smooth = SmoothVelocity(max_accel_m_s2, max_jerk_m_s3)
        self.anchor_ned: np.ndarray | None = None
        self.yaw_rad: float | None = None
        self.moving = False
        self.goal_z_ned: float | None = None  # the altitude a hand-over climbs to
        self.climb_m_s = 0.5

    @property
    def climbing(self) -> bool:
        return self.goal_z_ned is not None

    def reset(
        self, position_ned: np.ndarray, yaw_rad: float, goal_z_ned: float | None = None
    ) -> None:
        """Hold here with the current heading; with ``goal_z_ned``, climb (or sink) to it."""
        self.anchor_ned = position_ned.copy()
        self.goal_z_ned = goal_z_ned
        self.yaw_rad = yaw_rad
        self.moving = False
        self.smooth.reset()

    def shift(self, delta_ned: np.ndarray) -> None:
        """The estimate moved by ``delta_ned`` (an estimator reset): so does what is held,
        so that the vehicle stays where it physically is."""
        if self.anchor_ned is not None:
            self.anchor_ned = self.anchor_ned + np.asarray(delta_ned, dtype=float)
        if self.goal_z_ned is not None:
            self.goal_z_ned += float(delta_ned[2])

    def _toward_goal(self, dt_s: float) -> float:
        """Move the hold altitude toward the goal; the NED climb rate it moved at."""
        z, goal = self.anchor_ned[2], self.goal_z_ned
        step = self.climb_m_s * dt_s
        if abs(goal - z) <= step:
            self.anchor_ned[2] = goal
            self.goal_z_ned = None
            return 0.0
        direction = float(np.sign(goal - z))
        self.anchor_ned[2] = z + step * direction
        return self.climb_m_s * direction

    def update(
        self, position_ned: np.ndarray, command: VelocityCommand | None, dt_s: float
    ) -> Reference:
        if self.anchor_ned is None or self.yaw_rad is None:
            raise RuntimeError("VelocityReference.update before reset")
        target = np.zeros(3)
        yaw_rate = 0.0
        if command is not None and _finite_command(command):
            target = np.asarray(command.velocity_ned, dtype=float).copy()
            target[:2] = _clip_norm(target[:2], self.max_speed)
            target[2] = float(np.clip(target[2], -self.max_speed, self.max_descent))
            yaw_rate = min(
                max(float(command.yaw_rate_rad_s), -self.max_yaw_rate), self.max_yaw_rate
            )
        if target[2] != 0.0:
            self.goal_z_ned = None  # the operator's own climb or descent takes over
        climb_rate = self._toward_goal(dt_s) if self.goal_z_ned is not None else 0.0
        v, a = self.smooth.step(target, dt_s)
        self.yaw_rad += yaw_rate * dt_s
        at_rest = not np.any(target) and float(np.linalg.norm(v)) < AT_REST_M_S
        if at_rest:
            if self.moving:  # it has just come to rest: hold here
                self.anchor_ned[:2] = position_ned[:2]
                self.moving = False
                self.smooth.reset()
            return Reference(
                position_ned=self.anchor_ned.copy(),
                velocity_ned=np.array([0.0, 0.0, climb_rate]),
                yaw_rad=self.yaw_rad,
                yaw_rate_rad_s=yaw_rate,
            )
        self.moving = True
        self.anchor_ned[:2] = position_ned[:2]
        z = self.anchor_ned[2] + (v[2] if climb_rate == 0.0 else 0.0) * dt_s
        v = v + np.array([0.0, 0.0, climb_rate])
        self.anchor_ned[2] = float(
            np.clip(z, position_ned[2] - self.max_lead, position_ned[2] + self.max_lead)
        )
        return Reference(
            position_ned=self.anchor_ned.copy(),
            velocity_ned=v,
            acceleration_ned=a,
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=yaw_rate,
            position_axes=(False, False, True),
        )
