"""``companion sim-odometry``: a simulated LiDAR-inertial odometry, published over Zenoh as
``nav_msgs/Odometry`` CDR the way a ROS 2 odometry node's topic arrives (zenoh-bridge-ros2dds
or rmw_zenoh), from the simulator's truth (the mock's or PX4 SITL's control socket).

Its errors are those of such a source (FAST-LIO2-class, indoors):
- white noise: ``noise_m`` on the position (1.5 cm), ``noise_rad`` on the attitude;
- a slow drift: ``drift_per_m`` of the distance flown (0.3%), in a direction drawn once,
  and ``yaw_drift_per_rad`` of the yaw turned;
- latency: published ``latency_s`` (30 ms) after the moment it describes, stamped with that
  moment on the wall clock (ROS time), at ``rate_hz`` (50);
- an occasional dropout (``dropout_every_s``, ``dropout_s`` long) and an occasional
  relocalisation (``jump_every_s``): the drift so far taken back at once, a jump.
The same on request, on its control socket: ``{"cmd": "dropout", "s": 0.5}``,
``{"cmd": "jump", "m": [0.3, 0, 0]}`` (the pose jumps by that, NED), ``{"cmd": "status"}``.

Its world frame is the simulator's (ENU of the truth's NED): a map aligned with the world,
so that what the tests judge in the truth's frame means the same in the estimate's.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..core.frames import quat_from_rot
from ..edges.zenoh_session import zenoh_config
from ..odometry.frames import R_FLU_FRD, R_NED_ENU
from ..odometry.message import RosOdometry, encode_odometry
from .scene import yaw_matrix
from .vehicle import quat_to_rot


@dataclass(frozen=True)
class OdometryErrors:
    noise_m: float = 0.015
    noise_rad: float = 0.003
    velocity_noise_m_s: float = 0.02
    drift_per_m: float = 0.003
    yaw_drift_per_rad: float = 0.003
    latency_s: float = 0.03
    rate_hz: float = 50.0
    dropout_every_s: float | None = None
    dropout_s: float = 0.5
    jump_every_s: float | None = None
    seed: int = 7


class SimulatedOdometry:
    """The truth in, the odometry's view of it out (pure: time and truth come in)."""

    def __init__(self, errors: OdometryErrors) -> None:
        self.e = errors
        self.rng = np.random.default_rng(errors.seed)
        direction = self.rng.normal(size=3)
        direction[2] *= 0.3  # LIO drifts less in height (the ground is in every scan)
        self.drift_direction = direction / np.linalg.norm(direction)
        self.drift_ned = np.zeros(3)
        self.yaw_drift_rad = 0.0
        self.offset_ned = np.zeros(3)  # jumps asked for
        self._last: tuple[np.ndarray, float, float, np.ndarray] | None = None
        self.dropout_until = -math.inf
        self.jumps = 0
        self.dropouts = 0

    def drop(self, now: float, seconds: float) -> None:
        self.dropout_until = now + seconds
        self.dropouts += 1

    def jump(self, jump_ned: np.ndarray | None = None) -> None:
        """A relocalisation: ``jump_ned`` added, or the drift so far taken back."""
        if jump_ned is None:
            self.drift_ned, self.yaw_drift_rad = np.zeros(3), 0.0
        else:
            self.offset_ned = self.offset_ned + np.asarray(jump_ned, dtype=float)
        self.jumps += 1

    def observe(
        self, now: float, stamp_s: float, position_ned: np.ndarray, velocity_ned: np.ndarray,
        R: np.ndarray,
    ) -> RosOdometry | None:  # fmt: skip
        """The sample the odometry publishes for this true state (None in a dropout)."""
        e = self.e
        if e.dropout_every_s and self.rng.random() < 1.0 / (e.dropout_every_s * e.rate_hz):
            self.drop(now, e.dropout_s)
        if e.jump_every_s and self.rng.random() < 1.0 / (e.jump_every_s * e.rate_hz):
            self.jump()
        yaw = math.atan2(R[1, 0], R[0, 0])
        rates = np.zeros(3)
        if self._last is not None:
            last_p, last_yaw, last_t, last_R = self._last
            self.drift_ned += (
                e.drift_per_m * np.linalg.norm(position_ned - last_p) * (self.drift_direction)
            )
            self.yaw_drift_rad += e.yaw_drift_per_rad * abs(
                math.remainder(yaw - last_yaw, math.tau)
            )
            dt = now - last_t
            if dt > 0:  # body rates from the attitude's change
                dR = last_R.T @ R
                rates = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
                rates = rates / (2.0 * dt)
        self._last = (position_ned.copy(), yaw, now, R.copy())
        if now < self.dropout_until:
            return None
        position = position_ned + self.drift_ned + self.offset_ned
        position = position + self.rng.normal(0.0, e.noise_m, 3)
        tilt = self.rng.normal(0.0, e.noise_rad, 3)
        R_noisy = yaw_matrix(self.yaw_drift_rad + tilt[2]) @ R
        R_flu_to_enu = R_NED_ENU @ R_noisy @ R_FLU_FRD
        w, x, y, z = quat_from_rot(R_flu_to_enu)
        velocity_frd = R.T @ velocity_ned + self.rng.normal(0.0, e.velocity_noise_m_s, 3)
        pose_cov = np.diag([e.noise_m**2] * 3 + [e.noise_rad**2] * 3)
        twist_cov = np.diag([e.velocity_noise_m_s**2] * 3 + [0.01**2] * 3)
        return RosOdometry(
            stamp_s=stamp_s, frame_id="odom", child_frame_id="base_link",
            position_enu_m=R_NED_ENU @ position, quaternion_xyzw=np.array([x, y, z, w]),
            velocity_flu_m_s=R_FLU_FRD @ velocity_frd, rates_flu_rad_s=R_FLU_FRD @ rates,
            pose_covariance=pose_cov, twist_covariance=twist_cov,
        )  # fmt: skip


def truth(control_port: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(0.5)
        s.sendto(b'{"cmd": "status"}', ("127.0.0.1", control_port))
        status = json.loads(s.recvfrom(1 << 16)[0])
    return (
        np.array(status["position_ned"], dtype=float),
        np.array(status["velocity_ned"], dtype=float),
        quat_to_rot(np.array(status["q"], dtype=float)),
    )


def run(
    truth_control_port: int, key: str, listen: list[str], connect: list[str],
    errors: OdometryErrors, control_port: int | None = None, duration_s: float | None = None,
    zenoh_config_file: str = "",
) -> None:  # fmt: skip
    import zenoh

    source = SimulatedOdometry(errors)
    session = zenoh.open(zenoh_config("peer", listen, connect, zenoh_config_file))
    publisher = session.declare_publisher(key)
    control = None
    if control_port is not None:
        control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        control.bind(("127.0.0.1", control_port))
        control.setblocking(False)
    pending: deque[tuple[float, bytes]] = deque()
    period = 1.0 / errors.rate_hz
    start = next_sample = time.monotonic()
    published = 0
    try:
        while duration_s is None or time.monotonic() - start < duration_s:
            now = time.monotonic()
            if control is not None:
                published = _serve(control, source, now, published)
            if now >= next_sample:
                next_sample += period
                if next_sample < now:
                    next_sample = now + period
                try:
                    position, velocity, R = truth(truth_control_port)
                except (OSError, ValueError, KeyError):
                    time.sleep(0.1)  # the simulator is not up (yet)
                    continue
                if np.all(np.isfinite(position)):
                    sample = source.observe(now, time.time(), position, velocity, R)
                    if sample is not None:
                        pending.append((now + errors.latency_s, encode_odometry(sample)))
            while pending and pending[0][0] <= time.monotonic():
                publisher.put(pending.popleft()[1])
                published += 1
            wake = min(next_sample, pending[0][0] if pending else next_sample)
            time.sleep(max(0.0, min(wake - time.monotonic(), 0.005)))
    finally:
        session.close()


def _serve(control: socket.socket, source: SimulatedOdometry, now: float, published: int) -> int:
    while True:
        try:
            data, addr = control.recvfrom(65536)
        except BlockingIOError:
            return published
        try:
            request = json.loads(data)
            cmd = request.get("cmd")
            if cmd == "dropout":
                source.drop(now, float(request.get("s", 0.5)))
            elif cmd == "jump":
                source.jump(request.get("m"))
            elif cmd != "status":
                raise ValueError(f"unknown cmd {cmd!r}")
            reply = {"ok": True, "published": published, "jumps": source.jumps,
                     "dropouts": source.dropouts, "drift_ned": source.drift_ned.tolist(),
                     "offset_ned": source.offset_ned.tolist()}  # fmt: skip
        except Exception as exc:
            reply = {"ok": False, "error": str(exc)}
        control.sendto(json.dumps(reply).encode(), addr)
