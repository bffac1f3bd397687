"""The mocked PX4 at the MAVLink level, driven by a plain pymavlink peer."""

from __future__ import annotations

import os
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from companion.sim.mock_px4 import MockConfig, MockPX4
from companion.sim.processes import free_udp_port


@pytest.fixture
def peer(request):
    """A mock whose estimator is ready at once, unless the test says how long it takes."""
    ready_s = getattr(request, "param", 0.0)
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, dialect="common"
    )
    config = MockConfig(
        mavlink_port=port, control_port=free_udp_port(), duration_s=20, estimator_ready_s=ready_s
    )
    mock = MockPX4(config)
    thread = threading.Thread(target=mock.run, daemon=True)
    thread.start()
    assert gcs.wait_heartbeat(timeout=5) is not None
    yield gcs, mock
    mock.config.duration_s = 0.0
    thread.join(timeout=5)
    gcs.close()
    mock.control.close()


def command(gcs, cmd: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(1, 1, cmd, 0, *p)
    end = time.monotonic() + 3
    while time.monotonic() < end:
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack is not None and ack.command == cmd:
            return ack.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def test_heartbeat_is_a_px4_quadrotor(peer):
    gcs, _ = peer
    hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.type == mav.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mav.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_unsupported_commands_are_refused_not_ignored(peer):
    gcs, _ = peer
    assert command(gcs, mav.MAV_CMD_DO_SET_SERVO, 1, 1500) == mav.MAV_RESULT_UNSUPPORTED


def test_autopilot_version_on_request(peer):
    gcs, _ = peer
    assert (
        command(gcs, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        == mav.MAV_RESULT_ACCEPTED
    )
    msg = gcs.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
    assert msg.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_set_message_interval_is_honoured(peer):
    gcs, _ = peer
    assert (
        command(gcs, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ODOMETRY, 10_000)
        == mav.MAV_RESULT_ACCEPTED
    )
    time.sleep(0.3)
    while gcs.recv_match(blocking=False) is not None:
        pass
    count, end = 0, time.monotonic() + 1.0
    while time.monotonic() < end:
        if gcs.recv_match(type="ODOMETRY", blocking=True, timeout=0.1) is not None:
            count += 1
    assert 78 <= count <= 92  # PX4's schedule: 100 Hz asked, one every 11.7 ms


def test_offboard_refused_without_setpoints_and_failsafe_on_loss(peer):
    gcs, mock = peer
    custom = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert command(gcs, mav.MAV_CMD_DO_SET_MODE, custom, 6) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    mask = mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    for _ in range(20):
        gcs.mav.set_attitude_target_send(0, 1, 1, mask, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.55)
        time.sleep(0.02)
    assert command(gcs, mav.MAV_CMD_DO_SET_MODE, custom, 6) == mav.MAV_RESULT_ACCEPTED
    assert mock.mode_name == "OFFBOARD"
    time.sleep(1.5)  # no more setpoints: COM_OF_LOSS_T (1 s) later PX4 holds
    assert mock.mode_name == "AUTO.LOITER"


def test_refuse_arming_fault(peer):
    gcs, mock = peer
    mock.faults["refuse_arming"] = True
    assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_DENIED
    assert not mock.armed


@pytest.mark.parametrize("peer", [2.0], indirect=True)
def test_arming_is_denied_with_px4s_reason_until_the_estimator_is_ready(peer):
    gcs, _mock = peer
    assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_DENIED
    text = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
    assert "heading estimate not stable" in text.text
    status = gcs.recv_match(type="SYS_STATUS", blocking=True, timeout=2)
    assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    time.sleep(2.2)
    assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    status = gcs.recv_match(type="SYS_STATUS", blocking=True, timeout=2)
    assert status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK


def test_a_new_mode_shows_only_in_the_next_1_hz_heartbeat(peer):
    gcs, _mock = peer
    custom = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)  # just after a heartbeat
    asked = time.monotonic()
    assert command(gcs, mav.MAV_CMD_DO_SET_MODE, custom, 4, 3) == mav.MAV_RESULT_ACCEPTED
    while True:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        if (hb.custom_mode >> 24) & 0xFF == 3:
            break
    assert time.monotonic() - asked > 0.5  # not at once: the next 1 Hz heartbeat


def test_takeoff_is_done_within_nav_mc_alt_rad_of_the_altitude(peer):
    gcs, mock = peer
    mock.params["MIS_TAKEOFF_ALT"] = 2.0
    assert command(gcs, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert command(gcs, mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_ACCEPTED
    end = time.monotonic() + 10
    while mock.mode_name != "AUTO.LOITER" and time.monotonic() < end:
        time.sleep(0.01)
    altitude = -mock.physics.position_ned[2]
    assert 2.0 - 0.8 - 0.1 <= altitude <= 2.0 - 0.8 + 0.15, altitude
