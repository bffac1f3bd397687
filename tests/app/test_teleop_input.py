from __future__ import annotations

import math

import numpy as np
import pytest

from companion.app.teleop_input import TeleopInput, to_ned
from companion.teleop.mapping import StickMapping, StickState
from companion.teleop.message import TeleopMessage


class _Subscriber:
    def __init__(self) -> None:
        self.queue: list[TeleopMessage] = []

    def poll(self):
        return self.queue.pop(0) if self.queue else None


class _Joystick:
    def __init__(self) -> None:
        self.connected = True
        self.state = StickState({"ABS_RY": -1.0}, {"BTN_TR"})


def test_heading_frame_turns_with_the_yaw() -> None:
    m = TeleopMessage((1.0, 0.0, -0.5), frame="heading")
    assert to_ned(m, math.pi / 2) == pytest.approx([0.0, 1.0, -0.5])
    assert to_ned(TeleopMessage((1.0, 0.0, 0.0), frame="ned"), 1.0) == pytest.approx([1, 0, 0])


def test_zenoh_teleop_times_out_to_a_hover_and_says_why(caplog) -> None:
    sub = _Subscriber()
    t = TeleopInput("zenoh", 0.5, subscriber=sub)
    assert t.command(0.0, 0.0) is None
    assert t.reason == "no_teleop_yet"
    sub.queue.append(TeleopMessage((1.0, 0.0, 0.0), frame="ned"))
    c = t.command(1.0, 0.0)
    assert c is not None
    assert c.velocity_ned == pytest.approx([1.0, 0.0, 0.0])
    assert t.command(1.4, 0.0) is not None  # still fresh
    with caplog.at_level("WARNING"):
        assert t.command(1.6, 0.0) is None
    assert t.reason == "timeout"
    assert "reason=timeout action=hover" in caplog.text


def test_released_dead_man_over_the_network_is_an_immediate_hover() -> None:
    sub = _Subscriber()
    t = TeleopInput("zenoh", 0.5, subscriber=sub)
    sub.queue.append(TeleopMessage((1.0, 0.0, 0.0), enable=False))
    assert t.command(0.0, 0.0) is None
    assert t.reason == "deadman_released"


def test_joystick_lost_and_dead_man() -> None:
    js = _Joystick()
    t = TeleopInput("joystick", 0.5, joystick=js, mapping=StickMapping(deadband=0, expo=0))
    c = t.command(0.0, 0.0)
    assert c is not None
    assert c.velocity_ned[0] == pytest.approx(2.0)
    js.state.buttons.clear()
    assert t.command(0.1, 0.0) is None
    assert t.reason == "deadman_released"
    js.connected = False
    assert t.command(0.2, 0.0) is None
    assert t.reason == "joystick_lost"


def test_engage_is_a_button_press_never_a_network_message() -> None:
    js = _Joystick()
    t = TeleopInput("joystick", 0.5, joystick=js, mapping=StickMapping(engage_button="BTN_START"))
    assert not t.take_engage()
    js.state.buttons.add("BTN_START")
    assert t.take_engage()
    assert not t.take_engage()  # held: one press, one request
    js.state.buttons.discard("BTN_START")
    assert not t.take_engage()
    z = TeleopInput("zenoh", 0.5, subscriber=_Subscriber(), mapping=StickMapping(engage_button="X"))
    assert not z.take_engage()


def test_the_operator_channel_source() -> None:
    class _Op:
        def fresh_command(self, now, timeout):
            return None if now > 1.0 else "cmd"

    t = TeleopInput("operator", 0.5, operator=_Op())
    assert t.command(0.5, 0.0) == "cmd"
    assert t.command(2.0, 0.0) is None
    assert t.reason == "timeout"
    np.testing.assert_equal(t.source, "operator")
