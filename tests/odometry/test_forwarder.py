"""The forwarder on its own: payloads in, what would go to PX4 out (odometry/forwarder.py)."""

from __future__ import annotations

import json
import logging

import numpy as np
from pymavlink.dialects.v20 import common as mav

from companion.app.external_odometry import build_forwarder, odometry_keys
from companion.config import parse_settings
from companion.odometry.mavlink import odometry_json
from companion.odometry.message import RosOdometry, encode_odometry


def _payload(t: float, east: float = 0.0, pose_cov=None) -> bytes:
    return encode_odometry(RosOdometry(
        t, "odom", "base_link", np.array([east, 0.0, 1.0]), np.array([0.0, 0.0, 0.0, 1.0]),
        np.zeros(3), np.zeros(3), np.eye(6) * 1e-4 if pose_cov is None else pose_cov,
        np.eye(6) * 1e-4,
    ))  # fmt: skip


def _forwarder(sent, clock, **section):
    s = parse_settings(
        {"external_odometry": {"enabled": True, **section}}
    ).settings.external_odometry
    forwarder = build_forwarder(s, sent.append)
    forwarder.clock = lambda: clock[0]
    forwarder.wall_clock = lambda: clock[0] + 0.03  # the source's stamps 30 ms behind
    return forwarder


def test_good_samples_go_out_and_bad_ones_never_do(caplog):
    sent, clock = [], [100.0]
    f = _forwarder(sent, clock)
    for _k in range(10):
        clock[0] += 0.02
        f.handle(_payload(clock[0]))
    with caplog.at_level(logging.WARNING, logger="companion.odometry"):
        f.handle(b"not cdr")
        f.handle(_payload(clock[0]))  # time back (a duplicate)
        f.handle(_payload(clock[0] + 0.02, east=5.0))  # a jump
    assert len(sent) == 10
    assert f.forwarded == 10
    report = f.report()
    assert report["refused"] == {"time_back": 1, "jump": 1, "decode": 1}
    assert report["latency_ms_p50"] == 30.0
    assert {"decode", "time_back", "jump"} <= {
        r.message.split("reason=")[1].split()[0] for r in caplog.records if "refused" in r.message
    }
    np.testing.assert_allclose(sent[-1].position_ned_m, [0.0, 0.0, -1.0])


def test_a_source_that_stops_is_lost_once_and_back_with_its_next_sample(caplog):
    sent, clock = [], [0.0]
    f = _forwarder(sent, clock, lost_after_s=0.2)
    f.handle(_payload(0.0))
    clock[0] = 0.1
    assert not f.check_lost()
    clock[0] = 0.5
    with caplog.at_level(logging.WARNING, logger="companion.odometry"):
        assert f.check_lost()
        assert f.check_lost()
        f.handle(_payload(0.5))
    assert not f.lost
    events = [r.message.split()[0] for r in caplog.records]
    assert events == ["event=odometry_source_lost", "event=odometry_source_back"]


def test_a_source_without_covariance_is_sent_the_configured_one_and_logged(caplog):
    sent, clock = [], [0.0]
    f = _forwarder(sent, clock, position_std_m=0.05)
    with caplog.at_level(logging.WARNING, logger="companion.odometry"):
        f.handle(_payload(0.0, pose_cov=np.zeros((6, 6))))
        f.handle(_payload(0.02, pose_cov=np.zeros((6, 6))))
    assert sent[0].pose_covariance_ned[0, 0] == 0.05**2
    assert sum("covariance_configured" in r.message for r in caplog.records) == 1
    assert f.report()["covariance_configured"]


def test_a_failing_link_is_counted_not_raised():
    clock = [0.0]

    class Closed(list):
        def append(self, _):
            raise RuntimeError("link closed")

    f = _forwarder(Closed(), clock)
    assert f.handle(_payload(0.0)) is None
    assert f.send_errors == 1
    assert f.forwarded == 0


def test_the_mavlink_fields_are_odometrys():
    sent, clock = [], [0.0]
    _forwarder(sent, clock).handle(_payload(0.0))
    fields = json.loads(odometry_json(sent[0]))
    assert set(fields) == set(mav.MAVLink_odometry_message.fieldnames)
    assert fields["frame_id"] == mav.MAV_FRAME_LOCAL_NED
    assert fields["child_frame_id"] == mav.MAV_FRAME_BODY_FRD
    assert fields["estimator_type"] == mav.MAV_ESTIMATOR_TYPE_VISION
    assert len(fields["pose_covariance"]) == 21
    assert fields["pose_covariance"][0] == 1e-4


def test_both_key_styles_are_subscribed():
    s = parse_settings(
        {"external_odometry": {"key": "Odometry", "ros2_topic": "/Odometry", "ros2_domain": 3}}
    ).settings.external_odometry
    assert odometry_keys(s) == ["Odometry", "3/Odometry/nav_msgs::msg::dds_::Odometry_/*"]
