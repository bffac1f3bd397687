"""The mocked autopilot's own vehicle physics, independent of ``companion.core``.

A rigid quadrotor in NED/FRD driven the way PX4's rate controller drives a real one: body-rate
setpoints reach the body through a first-order rate loop, the normalised throttle becomes thrust
through a hover-throttle map (which need not match the app's) and a first-order motor lag.
Linear drag against the wind, gusts, a mass that may differ from the app's belief, and ground
contact. Nothing here imports the application's model: the controller must never be tested
only against its own equations.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class VehicleConfig:
    mass_kg: float = 2.58
    gravity_m_s2: float = 9.81
    hover_throttle: float = 0.5  # throttle giving m g of thrust (the truth, not the app's guess)
    max_thrust_factor: float = 2.0  # full throttle gives this times the hover thrust
    # Thrust ~ (1 - f) u + f u^2 of the throttle u (a propeller's curve; PX4's THR_MDL_FAC is
    # the same f, there to undo it): scaled so that ``hover_throttle`` still gives m g.
    thrust_curve_factor: float = 0.3
    # PX4's rate loop as identified on PX4 SITL's SIH (ULog vehicle_rates_setpoint against
    # vehicle_angular_velocity, docs/px4.md, "Flying PX4"): a first-order lag of 0.04 s after a
    # dead time of 0.05 s (roll/pitch); SIH's motors lag 0.05 s (SIH_T_TAU).
    rate_time_constant_s: float = 0.04
    rate_delay_s: float = 0.05
    motor_time_constant_s: float = 0.05
    linear_drag_n_s_m: float = 0.3
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    gust_time_constant_s: float = 2.0
    max_rate_rad_s: float = 8.0
    seed: int = 0


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Body-to-NED rotation of a unit quaternion [w, x, y, z]."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """The unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix (Shepperd's method)."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    return q if q[0] >= 0.0 else -q


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_from_yaw(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


@dataclass
class VehiclePhysics:
    config: VehicleConfig
    position_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    rates_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    thrust_n: float = 0.0
    on_ground: bool = True
    gust_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.config.seed)
        self._t_s = 0.0
        # Rate setpoints on their way through the dead time: (time sent, setpoint).
        self._rate_queue: deque[tuple[float, np.ndarray]] = deque()
        self._rate_sp_acting = np.zeros(3)

    def _delayed(self, rate_sp: np.ndarray) -> np.ndarray:
        """The setpoint the rate loop acts on now: the one sent ``rate_delay_s`` ago."""
        self._rate_queue.append((self._t_s, rate_sp))
        due = self._t_s - self.config.rate_delay_s
        while self._rate_queue and self._rate_queue[0][0] <= due + 1e-12:
            self._rate_sp_acting = self._rate_queue.popleft()[1]
        return self._rate_sp_acting

    @property
    def R(self) -> np.ndarray:
        return quat_to_rot(self.q)

    def thrust_of_throttle(self, throttle: float) -> float:
        c = self.config
        u = min(max(throttle, 0.0), 1.0)
        f, h = c.thrust_curve_factor, c.hover_throttle
        hover = c.mass_kg * c.gravity_m_s2
        curve = ((1.0 - f) * u + f * u * u) / ((1.0 - f) * h + f * h * h)
        return min(hover * curve, c.max_thrust_factor * hover)

    def step(self, dt: float, rate_sp_frd: np.ndarray, throttle: float, armed: bool) -> None:
        c = self.config
        rate_sp = (
            np.clip(rate_sp_frd, -c.max_rate_rad_s, c.max_rate_rad_s) if armed else 0 * rate_sp_frd
        )
        target_thrust = self.thrust_of_throttle(throttle) if armed else 0.0
        self._t_s += dt
        rate_sp = self._delayed(rate_sp)
        self.rates_frd += (dt / c.rate_time_constant_s) * (rate_sp - self.rates_frd)
        self.thrust_n += (dt / c.motor_time_constant_s) * (target_thrust - self.thrust_n)
        if c.gust_std_m_s > 0.0:
            a = dt / c.gust_time_constant_s
            self.gust_ned += -a * self.gust_ned + c.gust_std_m_s * math.sqrt(2 * a) * (
                self._rng.standard_normal(3)
            )
        wind = np.asarray(c.wind_ned_m_s) + self.gust_ned
        R = self.R
        accel = (
            np.array([0.0, 0.0, c.gravity_m_s2])
            - (self.thrust_n / c.mass_kg) * R[:, 2]
            - (c.linear_drag_n_s_m / c.mass_kg) * (self.velocity_ned - wind)
        )
        if self.on_ground:
            # Resting on the ground: only lift-off (net upward force) moves it.
            if accel[2] < 0.0:
                self.on_ground = False
            else:
                self.velocity_ned[:] = 0.0
                self.rates_frd *= 0.0 if not armed else 1.0
                self._integrate_attitude(dt)
                self._level_on_ground()
                return
        self.velocity_ned += accel * dt
        self.position_ned += self.velocity_ned * dt
        self._integrate_attitude(dt)
        if self.position_ned[2] >= 0.0 and self.velocity_ned[2] >= 0.0:
            self.position_ned[2] = 0.0
            self.velocity_ned[:] = 0.0
            self.on_ground = True

    def _integrate_attitude(self, dt: float) -> None:
        wx, wy, wz = (float(v) * dt for v in self.rates_frd)
        angle = math.sqrt(wx * wx + wy * wy + wz * wz)  # not np.linalg.norm: 500 Hz, tiny array
        if angle > 0.0:
            k = math.sin(angle / 2) / angle
            dq = np.array([math.cos(angle / 2), k * wx, k * wy, k * wz])
            q = quat_multiply(self.q, dq)
            self.q = q / math.sqrt(float(q @ q))

    def _level_on_ground(self) -> None:
        # Keep the heading, drop roll and pitch: the airframe sits on its legs.
        R = self.R
        yaw = math.atan2(R[1, 0], R[0, 0])
        self.q = quat_from_yaw(yaw)
        self.rates_frd[:2] = 0.0
