"""PX4's estimator against the configured odometry source (app/estimator_setup.py), the poses
perception may place scans with (perception_link.pose_unvouched), and what a mismatch
does to engaging (state_machine)."""

from __future__ import annotations

import pytest

from companion.app import state_machine as sm
from companion.app.estimator_setup import estimator_setup_problem, origin_problem
from companion.app.perception_link import pose_unvouched

GPS = {"EKF2_EV_CTRL": 0, "EKF2_GPS_CTRL": 7, "EKF2_MAG_TYPE": 0, "EKF2_HGT_REF": 1}
EXTERNAL = {"EKF2_EV_CTRL": 15, "EKF2_GPS_CTRL": 0, "EKF2_MAG_TYPE": 5, "EKF2_HGT_REF": 3}


@pytest.mark.parametrize(
    ("params", "external", "why"),
    [
        (GPS, False, None),
        (EXTERNAL, True, None),
        ({**GPS, "EKF2_EV_CTRL": 15}, True, "two headings"),  # EV yaw and the magnetometer
        ({**EXTERNAL, "EKF2_EV_CTRL": 0}, True, "does not fuse the odometry's position"),
        ({**EXTERNAL, "EKF2_EV_CTRL": 12}, True, "does not fuse the odometry's position"),
        (EXTERNAL, False, "nothing feeds it"),
        ({**EXTERNAL, "EKF2_EV_CTRL": 0}, False, "neither GPS"),
        ({**GPS, "EKF2_HGT_REF": None}, False, "did not report EKF2_HGT_REF"),
    ],
)
def test_the_estimator_setup_must_fit_the_odometry_source(params, external, why):
    problem = estimator_setup_problem(params, external)
    assert (problem is None) if why is None else (why in problem), problem


def test_an_origin_at_a_real_altitude_is_refused():
    assert origin_problem(None) is None
    assert origin_problem((47.39, 8.54, 0.0)) is None
    assert "489.0 m" in origin_problem((47.39, 8.54, 489.0))


@pytest.mark.parametrize(
    ("flags", "armable", "armed", "why"),
    [
        ((9.0, 511), True, False, None),
        ((9.0, 511), False, True, None),  # armed: PX4 no longer reports it armable
        ((9.0, 511), False, False, "preflight"),  # the heading not yet found
        ((9.0, 229), True, False, "not valid"),  # PX4 before an origin: no position
        ((9.0, 511 | 1024), True, False, "glitch"),
        ((1.0, 511), True, False, "old"),
        (None, True, False, "no ESTIMATOR_STATUS"),
    ],
)
def test_scans_are_placed_only_with_poses_px4_vouches_for(flags, armable, armed, why):
    problem = pose_unvouched(flags, 10.0, armable, armed)
    assert (problem is None) if why is None else (why in problem), problem


def _streaming(blocked: str | None, requested: bool = False) -> sm.Inputs:
    return sm.Inputs(
        connected=True, odometry_fresh=True, px4_offboard=False, px4_armed=False,
        px4_in_air=False, streaming_s=5.0, engage_requested=requested, fault=None,
        fault_cause_present=False, engage_blocked=blocked,
    )  # fmt: skip


def test_a_setup_that_does_not_fit_refuses_auto_and_operator_engage():
    why = "PX4 fuses no GPS and expects external odometry"
    for mode, requested in ((sm.EngageMode.AUTO, False), (sm.EngageMode.OPERATOR, True)):
        step = sm.step(sm.State.STREAMING, mode, _streaming(why, requested))
        assert step.state == sm.State.STREAMING
        assert why in step.reason
        assert sm.step(sm.State.STREAMING, mode, _streaming(None, requested)).state == (
            sm.State.ENGAGING
        )
    step = sm.step(sm.State.YIELDED, sm.EngageMode.OPERATOR, _streaming(why, True))
    assert step.state == sm.State.YIELDED
    assert why in step.reason
