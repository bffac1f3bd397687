"""The SIH-like estimator drift of the mock and the fast mode: its size, its consistency."""

from __future__ import annotations

import math

import numpy as np

from companion.sim.estimator_error import EstimatorDrift, EstimatorDriftConfig
from companion.sim.vehicle import quat_to_rot, rot_to_quat


def test_the_drift_is_as_large_as_pxs_ekf_on_sih_and_as_inconsistent():
    """The figures of PX4's EKF against SIH's truth (sim/estimator_error.py): velocity off by
    0.12-0.37 m/s rms, over seconds; position 0.14-0.41 m; the position error's own rate
    only 0.03-0.09 m/s and barely correlated with the velocity error."""
    c = EstimatorDriftConfig()
    drift = EstimatorDrift(c, seed=1)
    dt, v_err, p_err, heading = 0.01, [], [], []
    for _ in range(int(600 / dt)):  # 10 minutes
        drift.step(dt)
        v_err.append(drift.velocity_error_ned.copy())
        p_err.append(drift.position_error_ned.copy())
        heading.append(drift.heading_error_rad)
    v_err, p_err = np.array(v_err), np.array(p_err)
    assert 0.15 <= np.sqrt(np.mean(v_err[:, :2] ** 2)) <= 0.4
    assert np.abs(v_err[:, :2]).max() > 0.7  # and up to 0.9 at times
    lag = int(3.0 / dt)
    assert 0.3 <= np.corrcoef(v_err[:-lag, 0], v_err[lag:, 0])[0, 1] <= 0.85  # over seconds
    assert 0.05 <= np.sqrt(np.mean(v_err[:, 2] ** 2)) <= 0.15
    assert 0.12 <= np.sqrt(np.mean(p_err[:, :2] ** 2)) <= 0.45
    step = int(1.0 / dt)
    rate = (p_err[step:, :2] - p_err[:-step, :2]) / 1.0  # the 1 s rate, as measured
    assert 0.02 <= np.sqrt(np.mean(rate**2)) <= 0.1
    assert abs(np.corrcoef(rate[:, 0], v_err[step:, 0])[0, 1]) < 0.4
    assert math.degrees(np.abs(heading).max()) > 8.0  # SIH: up to 20 deg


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
