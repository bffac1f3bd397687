"""The estimates that make PX4's odometry fly well: a velocity consistent with PX4's own
position, and the horizontal acceleration model (9) does not explain."""

from __future__ import annotations

import numpy as np

from companion.core.disturbance import HorizontalDisturbance
from companion.core.frames import exp_so3
from companion.core.velocity_estimate import ConsistentVelocity

MASS, G = 2.58, 9.81


def test_a_velocity_biased_against_its_own_position_is_corrected():
    est = ConsistentVelocity(time_constant_s=1.0)
    true_v = np.array([1.0, -0.6, 0.0])
    reported_v = np.array([1.0, 0.0, 0.0])  # as PX4's EKF on SIH: 0.6 m/s off, east
    out = None
    for k in range(85 * 6):  # 6 s at PX4's 85 Hz
        t = k / 85.0
        out = est.update(t, true_v * t, reported_v, 0)
    np.testing.assert_allclose(out, true_v, atol=0.01)


def test_a_consistent_estimator_is_left_alone_and_a_jump_is_ignored():
    est = ConsistentVelocity()
    v = np.array([0.5, 0.2, -0.1])
    for k in range(500):
        t = k / 85.0
        jump = np.array([30.0, 0.0, 0.0]) if k >= 250 else np.zeros(3)  # an EKF reset
        out = est.update(t, v * t + jump, v, 0)
    np.testing.assert_allclose(out, v, atol=1e-6)
    assert est.rejected == 1


def test_the_correction_turned_off_flies_the_velocity_as_reported():
    est = ConsistentVelocity(time_constant_s=None)
    reported_v = np.array([1.0, 0.0, 0.0])
    for k in range(300):
        out = est.update(k / 85.0, np.array([1.0, -0.6, 0.0]) * k / 85.0, reported_v, 0)
    np.testing.assert_array_equal(out, reported_v)
    assert not est.bias_ned.any()


def test_drag_is_estimated_and_gravity_is_not_a_disturbance():
    obs = HorizontalDisturbance(time_constant_s=0.4)
    drag = np.array([-1.0, 0.3, 0.0])  # what SIH_KDV does at 1 m/s
    R = exp_so3(np.array([0.05, -0.1, 0.0]))
    thrust = MASS * G / R[2, 2]
    model_a = np.array([0.0, 0.0, G]) - thrust / MASS * R[:, 2]
    v = np.zeros(3)
    for k in range(300):
        t = k * 0.0117
        obs.update(t, v, R, thrust, MASS, G)
        v = v + (model_a + drag) * 0.0117
    np.testing.assert_allclose(obs.estimate_ned[:2], drag[:2], atol=1e-3)
    assert obs.estimate_ned[2] == 0.0  # the vertical is the hover adaptation's
