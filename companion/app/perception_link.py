"""The app's side of perception: the child process (perception/process.py), whether its
obstacles are fresh, the poses it is handed, and what an estimator reset does to its map.

No fresh obstacle set for ``perception.stale_timeout_s``: the tick ignores the operator and
brakes to a hover until clouds return, and the log and the ground station say so once per
change. Before the first cloud perception is "waiting", not stale (its age would be the
uptime).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..flightlog.records import cloud_record
from ..perception.transform import stamp_order
from .ground_notices import GroundNotices
from .obstacle_source import ObstacleSource

log = logging.getLogger("companion.app")

# ESTIMATOR_STATUS flags (MAVLink ESTIMATOR_STATUS_FLAGS) a pose must come with to place a
# scan: attitude, horizontal velocity, relative horizontal and absolute vertical position;
# and none of the faults.
ESTIMATOR_ATTITUDE, ESTIMATOR_VELOCITY_HORIZ, ESTIMATOR_POS_HORIZ_REL = 1, 2, 8
ESTIMATOR_POS_VERT_ABS, ESTIMATOR_GPS_GLITCH, ESTIMATOR_ACCEL_ERROR = 32, 1024, 2048
VOUCHED_FLAGS = (
    ESTIMATOR_ATTITUDE | ESTIMATOR_VELOCITY_HORIZ | ESTIMATOR_POS_HORIZ_REL | ESTIMATOR_POS_VERT_ABS
)
FAULT_FLAGS = ESTIMATOR_GPS_GLITCH | ESTIMATOR_ACCEL_ERROR
ESTIMATOR_STATUS_MAX_AGE_S = 5.0  # PX4 sends it at 1-2 Hz on the API link


def pose_unvouched(
    flags: tuple[float, int] | None, now: float, armable: bool, armed: bool
) -> str | None:
    """Why PX4 does not vouch for its pose now, or None. A pose is vouched for when its
    estimator says position and attitude are valid and faultless (ESTIMATOR_STATUS), and
    PX4 would let the vehicle arm or has (its preflight checks, the heading's among them,
    pass): a scan placed with a heading the EKF has not yet found puts the hallway ahead
    behind the vehicle (issue 30, item 7)."""
    if flags is None:
        return "no ESTIMATOR_STATUS from PX4"
    received_s, value = flags
    if now - received_s > ESTIMATOR_STATUS_MAX_AGE_S:
        return f"ESTIMATOR_STATUS {now - received_s:.1f} s old"
    if value & VOUCHED_FLAGS != VOUCHED_FLAGS:
        return f"estimator flags {value}: position or attitude not valid"
    if value & FAULT_FLAGS:
        return f"estimator flags {value}: a glitch or an accelerometer error"
    if not (armable or armed):
        return "PX4's preflight checks fail (heading not yet found?)"
    return None


class PerceptionLink:
    def __init__(
        self, settings, obstacles: ObstacleSource, notices: GroundNotices, clock=time.monotonic
    ) -> None:
        self.settings = settings  # the config's perception section
        self.obstacles = obstacles
        self.notices = notices
        self.clock = clock
        self.process = None  # PerceptionProcess, once started
        self.stale = False
        self.flight_log = None
        self._last_pose_stamp: float | None = None
        self.withheld_because: str | None = None  # why poses are not handed over now
        self.poses_withheld = 0

    @property
    def clouds(self) -> int | None:
        return None if self.process is None else self.process.clouds

    def start(self, flight_log) -> None:
        """The Zenoh/map child process (see perception/process.py for why a process)."""
        from ..perception.process import PerceptionProcess
        from ..perception.settings import perception_settings

        pc = self.settings
        self.flight_log = flight_log
        settings = perception_settings(pc, log_clouds=flight_log is not None)
        self.process = PerceptionProcess(settings, self.obstacles.publish, self.log_cloud)
        self.process.start()
        log.info(
            "event=perception_started keys=%s listen=%s connect=%s",
            settings.keys, pc.listen, pc.connect,
        )  # fmt: skip

    def fresh(self, now: float, flying: bool) -> bool:
        """Whether the obstacle set is recent enough to fly on (always, without perception)."""
        if self.process is None:
            return True
        age = now - self.obstacles.latest().stamp_s
        fresh = age <= self.settings.stale_timeout_s
        if fresh == self.stale:  # a change: say so once
            self.stale = not fresh
            if fresh:
                log.warning("event=perception_back")
            elif self.process.clouds == 0:  # never there: its "age" would be the uptime
                log.warning("event=perception_waiting reason='no cloud yet' action=brake_to_hover")
            else:
                log.warning("event=perception_stale age_s=%.2f action=brake_to_hover", age)
            if flying or fresh:
                self.notices.perception(now, not fresh, age if self.process.clouds else None)
        return fresh

    def hand_pose(self, odo, unvouched: str | None = None) -> None:
        """A new odometry sample to the map's pose history (after the setpoint is out:
        handing it over wakes a queue-feeder thread), unless PX4 does not vouch for it
        (``unvouched``: why; pose_unvouched). Without poses no scan is placed: perception
        goes stale and the vehicle brakes, rather than fly on a map built on a wrong pose."""
        if self.process is None:
            return
        if unvouched != self.withheld_because:
            if unvouched is None:
                log.warning("event=perception_poses_resumed withheld=%d", self.poses_withheld)
            else:
                log.warning("event=perception_poses_withheld reason=%r", unvouched)
            self.withheld_because = unvouched
        if unvouched is not None:
            self.poses_withheld += 1
            return
        stamp = odo.time_usec * 1e-6
        # The history's own rule: a clock that jumped back starts it again.
        if stamp_order(self._last_pose_stamp, stamp) != "stale":
            self._last_pose_stamp = stamp
            self.process.add_pose(stamp, odo.position_ned, odo.R_body_to_ned)

    def follow_reset(self, jump_ned: np.ndarray | None) -> str | None:
        """Move the map by an estimator reset's jump, or drop it (None: a turn). Returns what
        happened to the map, for the log; None without perception."""
        self._last_pose_stamp = None
        if self.process is None:
            return None
        self.process.reset_map(jump_ned)
        return "moved" if jump_ned is not None else "dropped"

    def log_cloud(self, points_ned: np.ndarray, stamp_s: float) -> None:
        """A decimated scan (about once a second) for the flight log; from perception's side."""
        if self.flight_log is not None:
            t = self.clock()
            self.flight_log.put("/cloud", t, cloud_record(t, points_ned, stamp_s))

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()
