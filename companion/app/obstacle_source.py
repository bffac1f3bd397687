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

The same difference gives the static points a margin the LiDAR's do not need. The LiDAR
measures a surface from the vehicle, so the map is right relative to it whatever the estimate's
error; a point in PX4's frame is only as near as the estimate says: with PX4's EKF on SIH
0.2 m (1 sigma) off, a vehicle stopped at eps = 0.5 m from a static wall by its estimate was
0.07-0.34 m from it in the truth in six approaches (0.49-0.73 m with k = 3, docs/px4.md). So
while the static points are in force the filter keeps ``eps + k sigma`` from them
(``eps_margin_m``; sigma the largest of the EKF's reported position standard deviations, k
``obstacles.estimate_sigmas``), capped.
"""

from __future__ import annotations

import logging
import math
import threading

import numpy as np

from ..core.obstacles import ObstacleSet

log = logging.getLogger(__name__)


class ObstacleSource:
    def __init__(
        self, points_ned: list, estimate_sigmas: float = 0.0, max_estimate_margin_m: float = 0.0
    ) -> None:
        self._set = ObstacleSet.from_points(np.array(points_ned, dtype=float).reshape(-1, 3))
        self._from_perception = False  # the static points are in force until a map is
        self.estimate_sigmas = estimate_sigmas
        self.max_estimate_margin_m = max_estimate_margin_m
        self.margin_m = 0.0  # the last eps_margin_m given
        self._margin_state: str | None = None  # "", "unknown", "capped": said on a change
        self.frame = 0  # estimator resets followed
        self.refused_old_frame = 0  # sets from perception mapped before the latest reset
        self._lock = threading.Lock()

    def latest(self) -> ObstacleSet:
        return self._set

    def eps_margin_m(self, position_variance_ned_m2: np.ndarray | None) -> float:
        """How much beyond eps the filter keeps from the set in force: ``k sigma`` (capped)
        for the static points, with sigma the EKF's largest position standard deviation;
        0 for a map from perception (measured from the vehicle), for no static points, and
        where the autopilot does not say its variance (then the log says so once)."""
        self.margin_m = self._margin(position_variance_ned_m2)
        return self.margin_m

    def _margin(self, position_variance_ned_m2: np.ndarray | None) -> float:
        if self._from_perception or self._set.count == 0 or self.estimate_sigmas == 0.0:
            return 0.0
        if position_variance_ned_m2 is None:
            self._say(
                "unknown",
                "event=estimate_margin_unknown reason='the autopilot sends "
                "no position variance' action='static points kept at eps alone'",
            )
            return 0.0
        sigma_m = math.sqrt(float(np.max(position_variance_ned_m2)))
        margin_m = self.estimate_sigmas * sigma_m
        if margin_m > self.max_estimate_margin_m:
            self._say(
                "capped",
                f"event=estimate_margin_capped sigma_m={sigma_m:.2f} "
                f"margin_m={self.max_estimate_margin_m:.2f} reason='the estimate is too "
                "uncertain to know where the static points are'",
            )
            return self.max_estimate_margin_m
        self._say("", f"event=estimate_margin sigma_m={sigma_m:.2f} margin_m={margin_m:.2f}")
        return margin_m

    def _say(self, state: str, line: str) -> None:
        if state != self._margin_state:
            self._margin_state = state
            log.warning(line)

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
