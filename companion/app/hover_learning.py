"""Learning the hover throttle in flight (core/thrust.py's model), from the odometry.

Two sources, one at a time: while PX4 flies the vehicle in the air (its takeoff, Hold), the
thrust PX4 commands (ATTITUDE_TARGET) against the vertical acceleration measured says what
hovering takes; while the app flies it, the throttle the app sent does. Both need the
acceleration, differenced from consecutive odometry samples and low-passed; a gap in the
samples (over 0.2 s) restarts the difference.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..core.thrust import ThrustInterface

AZ_KEEP, AZ_GAIN = 0.9, 0.1  # per sample: the vertical acceleration's low-pass
PX4_THRUST_MAX_AGE_S = 0.3  # ATTITUDE_TARGET this far from the sample: not the same instant


class HoverLearning:
    def __init__(self, thrust: ThrustInterface) -> None:
        self.thrust = thrust
        self.last_velocity: np.ndarray | None = None
        self.last_velocity_time: float | None = None
        self._az_filtered = 0.0

    def _vertical_acceleration(
        self, received_s: float, velocity_ned: np.ndarray
    ) -> tuple[float, float] | None:
        """(a_z low-passed, dt) from consecutive odometry samples; None after a gap."""
        t = received_s
        last_v, last_t = self.last_velocity, self.last_velocity_time
        self.last_velocity, self.last_velocity_time = velocity_ned, t
        if last_v is None or last_t is None or not 1e-4 < t - last_t < 0.2:
            return None
        a_z = (velocity_ned[2] - last_v[2]) / (t - last_t)
        self._az_filtered = self._az_filtered * AZ_KEEP + AZ_GAIN * a_z
        return self._az_filtered, t - last_t

    def from_own_throttle(self, received_s: float, tracked, throttle: float) -> None:
        """The app flies: the throttle it sent against the acceleration that followed."""
        sample = self._vertical_acceleration(received_s, tracked.velocity_ned)
        if sample is not None:
            self.thrust.adapt(throttle, sample[0], float(tracked.R_body_to_ned[2, 2]), sample[1])

    def from_px4(
        self, received_s: float, tracked, px4_thrust, status: Callable[[], object]
    ) -> None:
        """PX4 flies: its own thrust (``px4_thrust``: (time, throttle), or None) in the air
        (``status()``: the link's, asked only when a sample is usable)."""
        sample = self._vertical_acceleration(received_s, tracked.velocity_ned)
        if sample is None or px4_thrust is None:
            return
        if abs(received_s - px4_thrust[0]) > PX4_THRUST_MAX_AGE_S:
            return
        px4 = status()
        if px4.armed and px4.landed_state == "IN_AIR":
            r33 = float(tracked.R_body_to_ned[2, 2])
            self.thrust.observe_px4(px4_thrust[1], sample[0], r33, sample[1])
