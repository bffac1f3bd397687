"""ROS ENU/FLU odometry to PX4's NED/FRD (odometry/frames.py), and the message it rides in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.frames import exp_so3, rotation_from_quaternion, rotation_problem, yaw_of
from companion.odometry.frames import Extrinsic, from_px4_pose, to_px4
from companion.odometry.message import (
    OdometryDecodeError,
    RosOdometry,
    decode_odometry,
    encode_odometry,
)

IDENTITY = Extrinsic(np.eye(3), np.zeros(3))


def _sample(position_enu=(0.0, 0.0, 0.0), q_xyzw=(0.0, 0.0, 0.0, 1.0), v_flu=(0.0, 0.0, 0.0),
            w_flu=(0.0, 0.0, 0.0), pose_cov=None, stamp=1.0) -> RosOdometry:  # fmt: skip
    return RosOdometry(
        stamp, "odom", "base_link", np.array(position_enu, float), np.array(q_xyzw, float),
        np.array(v_flu, float), np.array(w_flu, float),
        np.eye(6) * 1e-4 if pose_cov is None else pose_cov, np.eye(6) * 4e-4,
    )  # fmt: skip


def _convert(sample: RosOdometry, extrinsic: Extrinsic = IDENTITY, use_twist: bool = True):
    return to_px4(sample, extrinsic, sample.pose_covariance, sample.twist_covariance, 0, use_twist)


def test_the_message_round_trips_through_cdr():
    s = _sample((1.0, 2.0, 3.0), (0.0, 0.0, math.sin(0.3), math.cos(0.3)), (0.5, 0.1, 0.0))
    d = decode_odometry(encode_odometry(s))
    assert d.stamp_s == pytest.approx(1.0)
    assert d.frame_id == "odom"
    assert d.child_frame_id == "base_link"
    np.testing.assert_allclose(d.position_enu_m, s.position_enu_m)
    np.testing.assert_allclose(d.quaternion_xyzw, s.quaternion_xyzw)
    np.testing.assert_allclose(d.pose_covariance, s.pose_covariance)


@pytest.mark.parametrize("payload", [b"", b"\x00\x01\x00\x00garbage", bytes(40)])
def test_what_is_no_odometry_is_refused_with_a_reason(payload):
    with pytest.raises(OdometryDecodeError, match="not a nav_msgs/Odometry"):
        decode_odometry(payload)


def test_enu_becomes_ned_and_flu_becomes_frd():
    # 1 m east, 2 m north, 3 m up; the body facing east (ROS's yaw 0), moving forward, turning
    # left (ROS: +z rate).
    v = _convert(_sample((1.0, 2.0, 3.0), v_flu=(1.0, 0.0, 0.0), w_flu=(0.0, 0.0, 0.5)))
    np.testing.assert_allclose(v.position_ned_m, [2.0, 1.0, -3.0])
    R = rotation_from_quaternion(*v.q_px4_to_ned_wxyz)
    assert yaw_of(R) == pytest.approx(math.pi / 2)  # facing east in NED
    np.testing.assert_allclose(v.velocity_frd_m_s, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(v.rates_frd_rad_s, [0.0, 0.0, -0.5], atol=1e-12)  # yaw left: -


def test_a_covariance_is_carried_on_the_new_axes():
    cov = np.diag([1.0, 4.0, 9.0, 0.1, 0.2, 0.3])  # east, north, up, about E, N, U
    v = _convert(_sample(pose_cov=cov))
    np.testing.assert_allclose(np.diag(v.pose_covariance_ned), [4.0, 1.0, 9.0, 0.2, 0.1, 0.3])


def test_without_the_twist_no_velocity_goes_to_px4():
    v = _convert(_sample(v_flu=(1.0, 0.0, 0.0)), use_twist=False)
    assert np.all(np.isnan(v.velocity_frd_m_s))
    assert np.all(np.isnan(v.velocity_covariance_frd))


def test_a_lever_arm_moves_the_position_and_adds_the_rotation_to_the_velocity():
    # The odometry's body 0.2 m ahead of PX4's, yawing at 1 rad/s: PX4's origin, 0.2 m
    # behind it, swings out to the right at 0.2 m/s while the odometry's body stands still.
    extrinsic = Extrinsic(np.eye(3), np.array([0.2, 0.0, 0.0]))
    v = _convert(_sample(w_flu=(0.0, 0.0, 1.0)), extrinsic)  # facing east in NED
    np.testing.assert_allclose(v.position_ned_m, [0.0, -0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(v.velocity_frd_m_s, [0.0, 0.2, 0.0], atol=1e-12)


unit = st.floats(-1.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(st.tuples(unit, unit, unit), st.tuples(unit, unit, unit), st.tuples(unit, unit, unit),
       st.tuples(unit, unit, unit))  # fmt: skip
def test_the_conversion_inverts_the_mounting(rotvec, mount_rotvec, position, lever):
    """Whatever the mounting, the pose an odometry so mounted reports converts back to the
    pose of PX4's body that it saw."""
    extrinsic = Extrinsic(exp_so3(np.array(mount_rotvec)), np.array(lever))
    R_px4 = exp_so3(3.0 * np.array(rotvec))
    p_ned = 10.0 * np.array(position)
    p_enu, q_xyzw = from_px4_pose(p_ned, R_px4, extrinsic)
    v = _convert(_sample(p_enu, q_xyzw), extrinsic)
    np.testing.assert_allclose(v.position_ned_m, p_ned, atol=1e-9)
    np.testing.assert_allclose(rotation_from_quaternion(*v.q_px4_to_ned_wxyz), R_px4, atol=1e-9)


@pytest.mark.parametrize(
    ("matrix", "why"),
    [
        (np.diag([1.0, 1.0, -1.0]), "reflection"),
        (np.diag([1.0, 2.0, 1.0]), "not orthonormal"),
        (np.full((3, 3), np.nan), "not a finite"),
    ],
)
def test_an_extrinsic_that_is_no_rotation_is_refused(matrix, why):
    assert why in rotation_problem(matrix)
    with pytest.raises(ValueError, match=why):
        Extrinsic(matrix, np.zeros(3))
