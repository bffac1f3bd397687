"""What the pilot's ground station is told of the filter, and how often: STATUSTEXT notices.

QGroundControl shows PX4's STATUSTEXT in its message list, speaks WARNING and above and pops up
CRITICAL and above. The app sends its own (through MAVSDK's server_utility, ``edges/px4.py``),
which PX4 forwards from the companion's link to the GCS link (both are started with ``-f``,
MAVLink forwarding). Severities are MAVLink's MAV_SEVERITY, used as PX4 uses them:

  engaged, LiDAR back            INFO (6)      the filter flies / sees again
  yielded to the pilot           NOTICE (5)    PX4 (or the pilot's switch) took over
  braking near an obstacle       WARNING (4)   "CBF: braking, obstacle 0.8 m ahead"
  LiDAR stale, odometry gap      WARNING (4)   the filter brakes to a hover / predicts
  external odometry lost / back  WARNING (4)   PX4 dead-reckons / fuses it again
  Hold and why                   CRITICAL (2)  the app asked PX4 to hold: a fault

Rate limits: a notice of one kind is sent at most once per its ``min_interval_s`` (braking 3 s,
gaps and staleness 5 s), and all notices together draw on a bucket of 5 refilled at 1 a second,
so a flapping condition never floods a 57600-baud telemetry radio. CRITICAL notices (Hold)
bypass the bucket: they are rare by nature and the pilot must see them. Texts are cut to the
50 characters a single STATUSTEXT carries.

Pure: ``now`` comes from the caller, the sender is injected (a recording function in tests).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

log = logging.getLogger("companion.ground_notices")

EMERGENCY, ALERT, CRITICAL, ERROR, WARNING, NOTICE, INFO, DEBUG = range(8)  # MAV_SEVERITY
STATUSTEXT_CHARS = 50
PREFIX = "CBF: "

BUCKET_SIZE = 5.0
BUCKET_REFILL_PER_S = 1.0
# The filter counts as braking hard once a collision row has been active this long with the
# command changed by at least this much (rad/s and N/s mixed, as the QP's deviation).
BRAKING_MIN_S = 0.3
BRAKING_MIN_DEVIATION = 0.5


@dataclass(frozen=True)
class Kind:
    name: str
    severity: int
    min_interval_s: float


ENGAGED = Kind("engaged", INFO, 1.0)
YIELDED = Kind("yielded", NOTICE, 1.0)
HOLD = Kind("hold", CRITICAL, 1.0)
BRAKING = Kind("braking", WARNING, 3.0)
PERCEPTION_STALE = Kind("perception_stale", WARNING, 5.0)
PERCEPTION_BACK = Kind("perception_back", INFO, 5.0)
ODOMETRY_GAP = Kind("odometry_gap", WARNING, 5.0)
ODOMETRY_SOURCE = Kind("odometry_source", WARNING, 2.0)


def direction_word(offset_ned: np.ndarray, yaw_rad: float) -> str:
    """Where ``offset_ned`` points as the pilot sees it from the vehicle: ahead, behind, left,
    right (in the heading's frame), above or below (if mostly vertical)."""
    north, east, down = (float(c) for c in offset_ned)
    horizontal = math.hypot(north, east)
    if abs(down) > horizontal:
        return "below" if down > 0 else "above"
    forward = north * math.cos(yaw_rad) + east * math.sin(yaw_rad)
    right = -north * math.sin(yaw_rad) + east * math.cos(yaw_rad)
    if abs(forward) >= abs(right):
        return "ahead" if forward > 0 else "behind"
    return "right" if right > 0 else "left"


class GroundNotices:
    """Decides which notices go out; ``send(severity, text)`` sends one (never blocks)."""

    def __init__(self, send: Callable[[int, str], None]) -> None:
        self._send = send
        self._last_s: dict[str, float] = {}
        self._tokens = BUCKET_SIZE
        self._tokens_at_s: float | None = None
        self._braking_since_s: float | None = None
        self._stale_told = False
        self.sent: list[tuple[float, int, str]] = []  # what went out (the status shows it)
        self.suppressed = 0

    # -- what the app reports -------------------------------------------------------------
    def state_changed(self, now: float, new_state: str, reason: str, px4_mode: str) -> None:
        if new_state == "flying":
            self.notify(now, ENGAGED, "engaged, safety filter flying")
        elif new_state == "yielded":
            self.notify(now, YIELDED, f"yielded to PX4 ({px4_mode})")

    def hold(self, now: float, why: str | None) -> None:
        self.notify(now, HOLD, f"Hold: {why or 'asked to stop'}")

    def perception(self, now: float, stale: bool, age_s: float | None) -> None:
        """A change of perception's freshness; "back" only follows a "stale" that was sent."""
        if stale:
            age = "no cloud yet" if age_s is None else f"{age_s:.1f} s old"
            self._stale_told = self.notify(now, PERCEPTION_STALE, f"LiDAR stale ({age}), braking")
        elif self._stale_told:
            self._stale_told = not self.notify(now, PERCEPTION_BACK, "LiDAR back")

    def odometry_gap(self, now: float, age_s: float) -> None:
        self.notify(now, ODOMETRY_GAP, f"odometry gap {age_s * 1e3:.0f} ms, predicting")

    def odometry_source(self, now: float, lost: bool) -> None:
        """A change of the external odometry (odometry/forwarder.py): lost or back."""
        text = "ext. odometry lost, PX4 dead-reckons" if lost else "ext. odometry back"
        self.notify(now, ODOMETRY_SOURCE, text)

    def filter_step(self, now: float, collision_active: bool, deviation: float,
                    nearest_offset_ned: Callable[[], np.ndarray | None],
                    yaw_rad: float) -> None:  # fmt: skip
        """Every flying tick: a notice once the filter has braked hard for BRAKING_MIN_S.
        ``nearest_offset_ned`` is only called when a notice is due (it costs a search)."""
        if not (collision_active and deviation >= BRAKING_MIN_DEVIATION):
            self._braking_since_s = None
            return
        if self._braking_since_s is None:
            self._braking_since_s = now
        if now - self._braking_since_s < BRAKING_MIN_S or not self._due(now, BRAKING):
            return
        offset = nearest_offset_ned()
        if offset is None:
            return
        distance = float(np.linalg.norm(offset))
        where = direction_word(offset, yaw_rad)
        self.notify(now, BRAKING, f"braking, obstacle {distance:.1f} m {where}")

    # -- the rate limits ------------------------------------------------------------------
    def _due(self, now: float, kind: Kind) -> bool:
        last = self._last_s.get(kind.name)
        return last is None or now - last >= kind.min_interval_s

    def notify(self, now: float, kind: Kind, text: str) -> bool:
        """Send ``PREFIX + text`` at ``kind``'s severity unless a rate limit says not now."""
        if not self._due(now, kind):
            self.suppressed += 1
            return False
        if self._tokens_at_s is not None:
            refill = (now - self._tokens_at_s) * BUCKET_REFILL_PER_S
            self._tokens = min(BUCKET_SIZE, self._tokens + max(refill, 0.0))
        self._tokens_at_s = now
        if kind.severity > CRITICAL:
            if self._tokens < 1.0:
                self.suppressed += 1
                return False
            self._tokens -= 1.0
        message = (PREFIX + text)[:STATUSTEXT_CHARS]
        self._last_s[kind.name] = now
        self.sent.append((now, kind.severity, message))
        del self.sent[:-50]
        try:
            self._send(kind.severity, message)
        except Exception as exc:  # the ground station is told nothing; the flight goes on
            log.warning("event=statustext_failed text=%r error=%r", message, exc)
        log.info("event=statustext severity=%d text=%r", kind.severity, message)
        return True


def braking_obstacle_offset(
    position_ned: np.ndarray, virtual_ned: np.ndarray | None, points_ned: np.ndarray
) -> np.ndarray | None:
    """The obstacle the filter brakes for, from the vehicle: the nearest point within 45 deg
    of the most critical row's virtual obstacle (17) (the floor below is often nearer than
    the wall braked for)."""
    if virtual_ned is None or len(points_ned) == 0:
        return None
    towards = virtual_ned - position_ned
    norm = float(np.linalg.norm(towards))
    if norm < 1e-6:
        return None
    offsets = points_ned - position_ned
    distances = np.sqrt(np.einsum("ij,ij->i", offsets, offsets))
    ahead = offsets @ (towards / norm) >= math.cos(math.radians(45.0)) * distances
    if not ahead.any():
        return towards
    candidates = np.flatnonzero(ahead)
    return offsets[candidates[int(np.argmin(distances[candidates]))]]
