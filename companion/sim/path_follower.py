"""An operator who follows a planned path as a careful pilot would (pure pursuit).

Speed along the path: at most the asked ``speed_m_s``; through a corner of turn angle theta,
no faster than a turn of radius ``R`` at ``lateral_accel_m_s2``, where R is the arc that
leaves the corner by ``corner_deviation_m`` (``R = delta / (1 / cos(theta / 2) - 1)``: a
10 deg bend does not slow a 3 m/s flight, a 90 deg corner is taken at 0.4 m/s); braking and
speeding up at ``accel_m_s2`` (under the teleop reference's own 2 m/s^2), to a stop at the
goal. The command at a position: that speed towards the point ``lookahead`` further along the
path than the path's nearest point (progress only moves forward).

``planned_time_s`` is the profile's own time from start to goal: the time a vehicle that
flew every command exactly would take; the benchmark compares the flight with it.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

GOAL_RADIUS_M = 0.2
MIN_SPEED_M_S = 0.3  # commanded at the start and the goal's approach, where the profile is 0
SAMPLE_M = 0.05


class PathFollower:
    def __init__(
        self,
        waypoints_ned: np.ndarray,
        speed_m_s: float,
        lateral_accel_m_s2: float = 1.5,
        accel_m_s2: float = 1.0,
        corner_deviation_m: float = 0.05,
    ) -> None:
        w = np.asarray(waypoints_ned, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or len(w) < 2:
            raise ValueError("a path needs at least two NED waypoints")
        self.points, self.s = _resampled(w)
        self.goal = w[-1]
        self.length_m = float(self.s[-1])
        self.speed = self._profile(w, speed_m_s, lateral_accel_m_s2, accel_m_s2,
                                   corner_deviation_m)  # fmt: skip
        flown = np.maximum(self.speed, MIN_SPEED_M_S)
        self.planned_time_s = float(np.sum(np.diff(self.s) * 2.0 / (flown[1:] + flown[:-1])))
        self.index = 0
        self.reached_s: float | None = None

    def _profile(self, w, speed, a_lat, accel, deviation) -> np.ndarray:
        v = np.full(len(self.s), float(speed))
        seg = np.diff(w, axis=0)
        vertex_s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(seg, axis=1))))
        for k in range(1, len(w) - 1):
            a, b = seg[k - 1], seg[k]
            cos_turn = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
            half = 0.5 * math.acos(max(-1.0, min(1.0, cos_turn)))
            excess = 1.0 / max(math.cos(half), 1e-6) - 1.0
            if excess > 1e-9:
                radius = deviation / excess
                at = int(np.argmin(np.abs(self.s - vertex_s[k])))
                v[at] = min(v[at], math.sqrt(a_lat * radius))
        v[0] = v[-1] = 0.0
        ds = np.diff(self.s)
        for i in range(len(v) - 2, -1, -1):  # braking into each limit
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * accel * ds[i]))
        for i in range(1, len(v)):  # speeding up out of it
            v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * accel * ds[i - 1]))
        return v

    def command(self, t_s: float, position_ned: np.ndarray) -> np.ndarray:
        """The NED velocity to fly at ``t_s`` (the operator's clock) from ``position_ned``."""
        p = np.asarray(position_ned, dtype=float)
        if (
            self.reached_s is None
            and np.linalg.norm(p - self.goal) < GOAL_RADIUS_M
            and (self.s[self.index] > self.length_m - 2.0 * GOAL_RADIUS_M)
        ):
            self.reached_s = t_s
        if self.reached_s is not None:
            return np.zeros(3)
        ahead = slice(self.index, min(len(self.s), self.index + int(2.0 / SAMPLE_M)))
        gaps = np.linalg.norm(self.points[ahead] - p, axis=1)
        self.index += int(np.argmin(gaps))
        speed = max(float(self.speed[self.index]), MIN_SPEED_M_S)
        lookahead = 0.2 + 0.25 * speed
        target_s = min(self.s[self.index] + lookahead, self.length_m)
        target = self.points[min(len(self.s) - 1, int(np.searchsorted(self.s, target_s)))]
        towards = target - p
        distance = float(np.linalg.norm(towards))
        if distance < 1e-6:
            return np.zeros(3)
        # Never faster than stops at the goal (the last lookahead is shorter than braking).
        speed = min(speed, max(MIN_SPEED_M_S, float(np.linalg.norm(self.goal - p))))
        return towards / distance * speed


def _resampled(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The polyline every SAMPLE_M (each waypoint kept), and the arc length at each point."""
    points = [w[0]]
    for a, b in itertools.pairwise(w):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / SAMPLE_M))
        points.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    p = np.array(points)
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))))
    return p, s
