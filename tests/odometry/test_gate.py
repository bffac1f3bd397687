"""What may reach PX4's EKF2 (odometry/gate.py, covariance.py)."""

from __future__ import annotations

import numpy as np

from companion.odometry import covariance
from companion.odometry.gate import GateSettings, OdometryGate
from companion.odometry.message import RosOdometry


def _at(t: float, east: float = 0.0, q=(0.0, 0.0, 0.0, 1.0), v=(0.0, 0.0, 0.0)) -> RosOdometry:
    return RosOdometry(
        t, "odom", "base_link", np.array([east, 0.0, 1.0]), np.array(q, float), np.array(v, float),
        np.zeros(3), np.eye(6) * 1e-4, np.eye(6) * 1e-4,
    )  # fmt: skip


def test_a_steady_stream_passes():
    gate = OdometryGate(GateSettings())
    assert all(gate.check(_at(0.02 * k)).accepted for k in range(50))
    assert gate.accepted == 50
    assert gate.reset_counter == 0


def test_bad_samples_are_refused_and_counted_by_reason():
    gate = OdometryGate(GateSettings())
    assert gate.check(_at(1.0)).accepted
    assert gate.check(_at(1.02, east=np.nan)).reason == "not_finite"
    assert gate.check(_at(1.04, q=(0.0, 0.0, 0.0, 1.1))).reason == "not_unit_quaternion"
    assert gate.check(_at(1.0)).reason == "time_back"  # a duplicate
    assert gate.check(_at(0.5)).reason == "time_back"
    assert gate.check(_at(1.06, east=1.5)).reason == "jump"
    assert gate.refused == {"not_finite": 1, "not_unit_quaternion": 1, "time_back": 2, "jump": 1}


def test_a_jump_beyond_the_bound_stays_refused():
    """The reference stays the last accepted pose: a source that leapt stays out."""
    gate = OdometryGate(GateSettings(max_jump_m=1.0))
    gate.check(_at(1.0))
    assert not any(gate.check(_at(1.0 + 0.02 * k, east=2.0)).accepted for k in range(1, 20))
    assert gate.check(_at(1.5, east=0.01)).accepted  # back where it was: accepted again


def test_a_relocalisation_is_passed_on_as_a_reset():
    gate = OdometryGate(GateSettings(max_jump_m=1.0, reset_jump_m=0.1))
    gate.check(_at(1.0))
    verdict = gate.check(_at(1.02, east=0.3))
    assert verdict.accepted
    assert verdict.reset
    assert abs(verdict.jump_m - 0.3) < 1e-9
    assert gate.reset_counter == 1
    assert not gate.check(_at(1.04, east=0.31)).reset  # from there on, a stream again
    assert gate.reset_counter == 1


def test_motion_at_the_reported_velocity_is_no_jump():
    """3 m/s forward (the body facing east) over a 0.2 s dropout: 0.6 m, explained."""
    gate = OdometryGate(GateSettings(reset_jump_m=0.1))
    gate.check(_at(1.0, v=(3.0, 0.0, 0.0)))
    verdict = gate.check(_at(1.2, east=0.6, v=(3.0, 0.0, 0.0)))
    assert verdict.accepted
    assert not verdict.reset


def test_a_source_without_covariance_gets_the_configured_one():
    configured = covariance.diagonal(0.02, 0.01)
    C, used = covariance.carried(np.zeros((6, 6)), configured)
    assert used
    assert np.array_equal(C, configured)
    C, used = covariance.carried(np.eye(6) * 1e-4, configured)
    assert not used
    assert C[0, 0] == 1e-4
    bad = np.eye(6)
    bad[1, 1] = -1.0
    assert covariance.carried(bad, configured)[1]
    assert covariance.carried(np.full((6, 6), np.nan), configured)[1]
