"""Odometry gaps are flown through on model (9)'s prediction, counted; beyond the limit the
state is unusable (the app then faults)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.app.odometry_timing import OdometryTracker
from companion.core.model import VehicleState, propagate
from companion.edges.px4 import Odometry

MASS, G = 2.58, 9.81


def odometry(t: float, position, velocity, R=None) -> Odometry:
    return Odometry(
        received_s=t,
        time_usec=int(t * 1e6),
        position_ned=np.array(position, float),
        velocity_ned=np.array(velocity, float),
        R_body_to_ned=np.eye(3) if R is None else R,
        rates_frd_rad_s=np.zeros(3),
    )


def test_between_samples_the_state_is_model_9s_prediction_with_what_was_sent():
    tracker = OdometryTracker(0.3, 0.01, MASS, G)
    odo = odometry(1.0, [0.0, 0.0, -1.3], [1.0, 0.0, 0.0])
    thrust = MASS * G * 1.05  # climbing a little
    first = tracker.update(1.0, odo, thrust)
    assert first.new_sample
    assert not first.predicted
    assert first.usable
    u = np.array([0.0, 0.2, 0.0, 1.0])
    tracker.commanded(u)
    later = tracker.update(1.05, odo, thrust)  # no new sample for 50 ms
    assert later.predicted
    assert later.usable
    expected = propagate(VehicleState(odo.position_ned, first.velocity_ned, np.eye(3), thrust),
                         u, 0.05, MASS, G)  # fmt: skip
    np.testing.assert_allclose(later.position_ned, expected.position_ned, atol=1e-9)
    np.testing.assert_allclose(later.velocity_ned, expected.velocity_ned, atol=1e-9)
    assert later.position_ned[0] == pytest.approx(0.05, abs=1e-3)  # it moved on at 1 m/s


def test_a_gap_is_counted_and_one_beyond_the_limit_is_unusable():
    tracker = OdometryTracker(0.3, 0.01, MASS, G)
    t = 0.0
    for _ in range(10):
        tracker.update(t, odometry(t, [0, 0, -1], [0, 0, 0]), MASS * G)
        t += 0.0117
    last = odometry(t, [0, 0, -1], [0, 0, 0])
    tracker.update(t, last, MASS * G)
    assert tracker.update(t + 0.2, last, MASS * G).usable  # 200 ms: flown through
    assert not tracker.update(t + 0.31, last, MASS * G).usable  # beyond 0.3 s
    tracker.update(t + 0.32, odometry(t + 0.32, [0, 0, -1], [0, 0, 0]), MASS * G)
    assert tracker.stats.gaps == 1
    assert tracker.stats.longest_s == pytest.approx(0.32)
    assert tracker.stats.predicted_ticks == 2


def test_no_odometry_is_unusable():
    tracker = OdometryTracker(0.3, 0.01, MASS, G)
    assert not tracker.update(0.0, None, MASS * G).usable
