"""The SIH-like estimator drift of the mock and the fast mode: its size, its consistency."""

from __future__ import annotations

import math

import numpy as np

from companion.sim.estimator_error import EstimatorDrift, EstimatorDriftConfig
from companion.sim.vehicle import quat_to_rot, rot_to_quat


def test_the_drift_is_as_large_as_pxs_ekf_on_sih_and_consistent():
    c = EstimatorDriftConfig()
    drift = EstimatorDrift(c, seed=1)
    dt, v_err, p_err, heading = 0.01, [], [], []
    for _ in range(int(600 / dt)):  # 10 minutes
        before = drift.position_error_ned.copy()
        drift.step(dt)
        v_err.append(drift.velocity_error_ned.copy())
        p_err.append(drift.position_error_ned.copy())
        heading.append(drift.heading_error_rad)
        # the estimate's position moves with its velocity, but for the GPS's pull
        rate = (drift.position_error_ned - before) / dt
        np.testing.assert_allclose(
            rate, drift.velocity_error_ned - before / c.gps_pull_tau_s, atol=1e-9
        )
    v_err, p_err = np.array(v_err), np.array(p_err)
    horizontal_rms = np.sqrt(np.mean(v_err[:, :2] ** 2))
    assert 0.2 <= horizontal_rms <= 0.4  # SIH: 0.23-0.34 m/s rms
    assert np.abs(v_err[:, :2]).max() > 0.7  # and up to 0.9 at times
    assert 0.05 <= np.sqrt(np.mean(v_err[:, 2] ** 2)) <= 0.15
    assert 0.3 <= np.sqrt(np.mean(p_err[:, :2] ** 2)) <= 1.5
    assert math.degrees(np.abs(heading).max()) > 8.0  # SIH: 3-15 deg


def test_the_reported_attitude_is_the_truth_turned_by_the_errors():
    drift = EstimatorDrift(EstimatorDriftConfig(), seed=2)
    for _ in range(3000):
        drift.step(0.01)
    R_true = quat_to_rot(
        np.array([0.96, 0.1, -0.2, 0.17]) / np.linalg.norm([0.96, 0.1, -0.2, 0.17])
    )
    p, v, R = drift.apply(np.zeros(3), np.ones(3), R_true)
    np.testing.assert_allclose(p, drift.position_error_ned)
    np.testing.assert_allclose(v, 1.0 + drift.velocity_error_ned)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    angle = math.degrees(math.acos(np.clip((np.trace(R @ R_true.T) - 1) / 2, -1, 1)))
    assert 0.0 < angle < 30.0
    np.testing.assert_allclose(quat_to_rot(rot_to_quat(R)), R, atol=1e-12)


def test_none_reports_the_truth():
    drift = EstimatorDrift(EstimatorDriftConfig(), seed=3)
    p, _, R = drift.apply(np.array([1.0, 2.0, -3.0]), np.zeros(3), np.eye(3))
    np.testing.assert_allclose(p, [1.0, 2.0, -3.0])
    np.testing.assert_allclose(R, np.eye(3))
