"""Sensor to world: extrinsics, and the vehicle pose at the scan's own time stamp.

A scan is stamped when it was taken, and arrives tens of milliseconds later; at 3 m/s the pose
at arrival is 10 cm off. The odometry history interpolates the pose at the stamp (linear in
position, slerp in attitude); stamps outside the history are refused, not extrapolated.

The history's stamps only move forward, but the clock behind them can jump back: an autopilot
reboot, a time resync, or one sample stamped far ahead (a glitch) after which every honest
stamp is "older". Dropping those forever froze perception for the rest of a flight
(issue 13, item 2). ``stamp_order`` is the one rule: a stamp more than ``CLOCK_RESET_S``
behind the newest means the clock was reset, and the history starts again from it.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..core.frames import quat_from_rot, rotation_from_quaternion


@dataclass(frozen=True)
class Extrinsics:
    """Sensor frame -> body FRD: ``p_body = R_body_sensor @ p_sensor + t_body_sensor``."""

    R_body_sensor: np.ndarray
    t_body_sensor_m: np.ndarray

    @staticmethod
    def identity() -> Extrinsics:
        return Extrinsics(np.eye(3), np.zeros(3))


def rot_from_quat(q: np.ndarray) -> np.ndarray:
    return rotation_from_quaternion(*(float(c) for c in q))


def slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(dot)
    return (math.sin((1 - a) * theta) * q0 + math.sin(a * theta) * q1) / math.sin(theta)


STAMP_TOLERANCE_S = 1e-6
# Farther back than this, a stamp is not a late sample but a clock that was reset (or a
# newest stamp that was a glitch ahead): odometry arrives at 30-250 Hz, never a second late.
CLOCK_RESET_S = 1.0


def stamp_order(newest_s: float | None, stamp_s: float) -> str:
    """What a pose stamped ``stamp_s`` is to a history whose newest stamp is ``newest_s``:
    ``"next"`` (newer: keep it), ``"stale"`` (not finite, a duplicate, or a little older:
    drop it) or ``"reset"`` (more than ``CLOCK_RESET_S`` older: the clock jumped back, so
    start again from this one)."""
    if not math.isfinite(stamp_s):
        return "stale"
    if newest_s is None or stamp_s > newest_s:
        return "next"
    return "reset" if newest_s - stamp_s > CLOCK_RESET_S else "stale"


class PoseHistory:
    """The last ``horizon_s`` of poses (stamp, position NED, body->NED quaternion)."""

    def __init__(self, horizon_s: float = 2.0) -> None:
        self.horizon_s = horizon_s
        self._t: deque[float] = deque()
        self._x: deque[np.ndarray] = deque()
        self._q: deque[np.ndarray] = deque()

    def add(self, stamp_s: float, position_ned: np.ndarray, R_body_to_ned: np.ndarray) -> str:
        """Keep the pose (or not): ``stamp_order``'s verdict on its stamp."""
        order = stamp_order(self._t[-1] if self._t else None, stamp_s)
        if order == "stale":
            return order  # out of order or duplicate: the history stays monotonic
        if order == "reset":
            self._t.clear()
            self._x.clear()
            self._q.clear()
        self._t.append(stamp_s)
        self._x.append(np.asarray(position_ned, dtype=float).copy())
        self._q.append(quat_from_rot(np.asarray(R_body_to_ned, dtype=float)))
        while self._t and self._t[0] < stamp_s - self.horizon_s:
            self._t.popleft()
            self._x.popleft()
            self._q.popleft()
        return order

    def shift(self, jump_ned: np.ndarray) -> None:
        """Every pose moved by ``jump_ned``: the history in the frame an estimator reset
        moved to, so a scan stamped before the reset is still placed (in the new frame)."""
        jump = np.asarray(jump_ned, dtype=float)
        self._x = deque(x + jump for x in self._x)

    def at(self, stamp_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(position, R) at ``stamp_s``, or None outside the history."""
        t = self._t
        if not t or stamp_s < t[0] - STAMP_TOLERANCE_S or stamp_s > t[-1] + STAMP_TOLERANCE_S:
            return None
        # A stamp a hair past an end (CDR keeps nanoseconds; a float time does not round-trip
        # through them exactly) is that end's pose.
        stamp_s = min(max(stamp_s, t[0]), t[-1])
        i = bisect.bisect_left(t, stamp_s)
        if t[i] == stamp_s:
            return self._x[i], rot_from_quat(self._q[i])
        a = (stamp_s - t[i - 1]) / (t[i] - t[i - 1])
        x = (1 - a) * self._x[i - 1] + a * self._x[i]
        return x, rot_from_quat(slerp(self._q[i - 1], self._q[i], a))


def sensor_to_world(
    points_sensor: np.ndarray, extrinsics: Extrinsics, position_ned: np.ndarray, R: np.ndarray
) -> np.ndarray:
    R_ws = R @ extrinsics.R_body_sensor
    t_ws = R @ extrinsics.t_body_sensor_m + position_ned
    return points_sensor @ R_ws.T + t_ws
