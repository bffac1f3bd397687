"""The mock's EKF on external odometry (sim/vision_estimator.py) and the simulated odometry
it is fed (sim/odometry_publisher.py), against what PX4 SITL did (docs/px4.md)."""

from __future__ import annotations

import numpy as np

from companion.sim.odometry_publisher import OdometryErrors, SimulatedOdometry
from companion.sim.vision_estimator import NO_AID_TIMEOUT_S, VisionEstimator

R = np.eye(3)


def _fed(estimator: VisionEstimator, t: float, error=(0.0, 0.0, 0.0), resets: int = 0):
    estimator.record_truth(t, np.zeros(3), R)
    estimator.on_vision(t, np.array(error, float), R, resets)


def test_the_estimate_follows_the_odometrys_error_and_resets_to_a_jump():
    ekf = VisionEstimator(ev_delay_s=0.0)
    for k in range(50):
        _fed(ekf, 0.02 * k, (0.05, 0.0, 0.0))
    position, _, _ = ekf.estimate(1.0, np.zeros(3), np.zeros(3), R)
    assert abs(position[0] - 0.05) < 1e-3
    assert ekf.resets == 0
    _fed(ekf, 1.02, (0.35, 0.0, 0.0), resets=1)  # the source relocalised: announced
    assert ekf.resets == 1
    assert abs(ekf.error_ned[0] - 0.35) < 1e-12


def test_a_gap_is_dead_reckoned_then_reset_and_a_long_one_loses_the_position():
    ekf = VisionEstimator(ev_delay_s=0.0)
    _fed(ekf, 0.0)
    drifted, _, _ = ekf.estimate(0.5, np.zeros(3), np.zeros(3), R)
    assert 0.0 < np.linalg.norm(drifted) < 0.02  # 0.5 s on the IMU
    _fed(ekf, 0.5)
    assert ekf.resets == 1  # back after a gap: EKF2 resets to it, as PX4 SITL did
    assert ekf.aided(0.5 + NO_AID_TIMEOUT_S - 0.1)
    assert not ekf.aided(0.5 + NO_AID_TIMEOUT_S + 0.1)


def test_the_simulated_odometry_drifts_with_the_distance_and_drops_out():
    source = SimulatedOdometry(OdometryErrors(noise_m=0.0, drift_per_m=0.01))
    for k in range(101):  # 10 m north at 5 m/s
        p = np.array([0.1 * k, 0.0, -1.0])
        sample = source.observe(0.02 * k, 0.02 * k, p, np.array([5.0, 0.0, 0.0]), R)
    assert abs(np.linalg.norm(source.drift_ned) - 0.1) < 1e-9  # 1% of 10 m
    # ROS ENU: north is y, up is z
    assert abs(sample.position_enu_m[1] - 10.0) < 0.11
    assert abs(sample.position_enu_m[2] - 1.0) < 0.11
    source.drop(2.0, 0.5)
    assert source.observe(2.1, 2.1, p, np.zeros(3), R) is None
    assert source.observe(2.6, 2.6, p, np.zeros(3), R) is not None
    source.jump()  # a relocalisation takes the drift back
    assert np.linalg.norm(source.drift_ned) == 0.0
