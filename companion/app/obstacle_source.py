"""The obstacles the filter flies on, in the estimate's current frame.

One immutable ``ObstacleSet`` at a time, swapped by reference (the loop never waits for the
map): the static points of the configuration until perception publishes the LiDAR map's.

An estimator reset (PX4's EKF jumps its estimate by ``J`` and says so in ODOMETRY's
``reset_counter``) changes where the estimate puts the vehicle, not PX4's local frame: the
EKF's origin stays. The two kinds of obstacle follow it differently:

- The configuration's static points are given in that local frame (surveyed, or known from
  the site): a reset moves neither them nor the frame they are in, so they stay, whatever the
  reset did, a turn included. (PX4 resets its attitude on the ground at start, as its
  heading aligns: on SIH, 0.2-1.8 deg. Dropping the static points then flew the vehicle
  through a configured wall.)
- The LiDAR map was placed with the estimate's pose, so it carries the estimate's error: a
  surface the map has at ``x`` is at ``x + J`` after the reset. So a set from perception in
  force is moved by ``J`` at once, in the tick that sees the reset, and the filter never flies
  without the surfaces it knew. Perception, in another process, learns of the reset a little
  later (the pose queue) and moves its map by the same ``J``; a set it publishes from before
  that (mapped in the old frame) is refused: every set from perception carries the number of
  resets its map has followed (its ``frame``), and only the current frame's are taken. A reset
  with a turn in it (a heading reset) cannot be followed by a translation: the set is emptied
  and perception starts its map again, as its stamp says stale.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from ..core.obstacles import ObstacleSet


class ObstacleSource:
    def __init__(self, points_ned: list) -> None:
        self._set = ObstacleSet.from_points(np.array(points_ned, dtype=float).reshape(-1, 3))
        self._from_perception = False  # the static points are in force until a map is
        self.frame = 0  # estimator resets followed
        self.refused_old_frame = 0  # sets from perception mapped before the latest reset
        self._lock = threading.Lock()

    def latest(self) -> ObstacleSet:
        return self._set

    def publish(self, obstacles: ObstacleSet, frame: int | None = None) -> None:
        """A new set; ``frame`` (perception's resets followed) must be the current one."""
        with self._lock:
            if frame is not None and frame != self.frame:
                self.refused_old_frame += 1
                return
            self._set = obstacles
            self._from_perception = True

    def follow_reset(self, jump_ned: np.ndarray | None) -> str:
        """The estimate moved by ``jump_ned`` (None: it turned too). A map from perception
        moves with it (or, after a turn, cannot be placed in the new frame and is dropped,
        stale); the static points stay where the configuration put them. Returns which:
        ``"moved"``, ``"dropped"`` or ``"kept"``."""
        with self._lock:
            self.frame += 1
            old = self._set
            if not self._from_perception:
                return "kept"
            if jump_ned is None:
                self._set = ObstacleSet.from_points(np.empty((0, 3)), stamp_s=-math.inf)
                return "dropped"
            moved = old.points_ned + np.asarray(jump_ned, dtype=float)
            self._set = ObstacleSet.from_points(moved, stamp_s=old.stamp_s)
            return "moved"
