"""Conversions at the PX4 edge and the operator channel's refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.core.frames import rotation_from_euler_frd, rotation_from_quaternion
from companion.edges.operator import OperatorChannel


def test_quaternion_to_body_to_ned_rotation():
    roll, pitch, yaw = 0.1, -0.2, 0.7
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
    np.testing.assert_allclose(
        rotation_from_quaternion(*q), rotation_from_euler_frd(roll, pitch, yaw), atol=1e-12
    )
    # Unnormalised input is normalised; a zero quaternion is NaN (the loop then refuses it).
    np.testing.assert_allclose(
        rotation_from_quaternion(*(2 * x for x in q)),
        rotation_from_euler_frd(roll, pitch, yaw),
        atol=1e-12,
    )
    assert np.isnan(rotation_from_quaternion(0, 0, 0, 0)).all()


class FakeTransport:
    def __init__(self) -> None:
        self.sent: list[dict] = []

    def sendto(self, data: bytes, addr) -> None:
        self.sent.append(json.loads(data))


@pytest.mark.parametrize(
    "payload",
    [
        b"not json",
        b"[1, 2]",
        b'{"cmd": "velocity", "ned": [1, "x", 0]}',
        b'{"cmd": "velocity", "ned": [NaN, 0, 0]}',
        b'{"cmd": "velocity", "ned": [1, 0]}',
        b'{"cmd": "arm"}',
        b'{"cmd": "inject_stall", "seconds": 5}',
        b"[" * 1000 + b"]" * 23,  # nested deeper than Python recurses (issue 13, item 3)
        b'{"cmd": "velocity", "ned": [' + b"[" * 1500 + b"]" * 1500 + b", 0, 0]}",
        b'{"cmd": "status", "pad": "' + b"x" * 5000 + b'"}',  # beyond the size limit
    ],
)
def test_operator_channel_refuses_bad_requests(payload):
    channel = OperatorChannel(lambda: {})
    transport = FakeTransport()
    channel.connection_made(transport)
    channel.datagram_received(payload, ("127.0.0.1", 1))
    assert transport.sent[-1]["ok"] is False
    assert channel.rejected == 1
    assert channel.command is None
    assert channel.stall_request_s == 0.0


def test_on_a_vehicle_link_the_channel_does_not_steer():
    """Issue 13, item 5: it has no authentication; there it answers status only."""
    channel = OperatorChannel(lambda: {"state": "flying"}, allow_engage=False, allow_steer=False)
    transport = FakeTransport()
    channel.connection_made(transport)
    channel.datagram_received(b'{"cmd": "velocity", "ned": [1, 0, 0]}', ("127.0.0.1", 1))
    assert transport.sent[-1]["ok"] is False
    assert "refused on a vehicle link" in transport.sent[-1]["error"]
    assert channel.command is None
    channel.datagram_received(b'{"cmd": "status"}', ("127.0.0.1", 1))
    assert transport.sent[-1] == {"ok": True, "state": "flying"}


def test_a_velocity_without_ned_says_what_is_missing():
    channel = OperatorChannel(lambda: {})
    transport = FakeTransport()
    channel.connection_made(transport)
    channel.datagram_received(b'{"cmd": "velocity"}', ("127.0.0.1", 1))
    assert transport.sent[-1] == {
        "ok": False,
        "error": "velocity needs 'ned': [north, east, down] in m/s",
    }


def test_a_fault_of_the_channels_own_is_answered_and_counted():
    def broken_status() -> dict:
        raise RuntimeError("a bug")

    channel = OperatorChannel(broken_status)
    transport = FakeTransport()
    channel.connection_made(transport)
    channel.datagram_received(b'{"cmd": "status"}', ("127.0.0.1", 1))
    assert transport.sent[-1] == {"ok": False, "error": "internal error: RuntimeError"}
    assert channel.rejected == 1


def test_operator_velocity_expires():
    channel = OperatorChannel(lambda: {})
    channel.connection_made(FakeTransport())
    channel.datagram_received(b'{"cmd": "velocity", "ned": [1, 0, 0]}', ("127.0.0.1", 1))
    cmd = channel.command
    assert cmd is not None
    assert channel.fresh_command(cmd.received_s + 0.1, 0.5) is cmd
    assert channel.fresh_command(cmd.received_s + 0.6, 0.5) is None


def test_on_a_vehicle_link_a_network_engage_is_refused_and_says_what_engages():
    channel = OperatorChannel(lambda: {}, allow_engage=False)
    transport = FakeTransport()
    channel.connection_made(transport)
    channel.datagram_received(b'{"cmd": "engage"}', ("10.0.0.9", 1))
    assert transport.sent[-1]["ok"] is False
    assert "engage button" in transport.sent[-1]["error"]
    assert channel.take_engage() is False
