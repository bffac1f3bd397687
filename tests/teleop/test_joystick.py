"""The evdev edge, fed from recorded events and from a device that vanishes."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from evdev import ecodes

from companion.teleop import joystick as joystick_module
from companion.teleop.joystick import Joystick, StickDecoder
from companion.teleop.mapping import StickMapping, stick_command

RECORDING = Path(__file__).parent / "data" / "gamepad_forward_then_release.jsonl"


def replay(path: Path):
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    decoder = StickDecoder({k: tuple(v) for k, v in rows[0]["ranges"].items()})
    for row in rows[1:]:
        decoder.apply(row["type"], row["code"], row["value"])
        yield row, decoder.state


def test_recorded_push_forward_then_dead_man_release() -> None:
    mapping = StickMapping()
    commands = [(row, stick_command(state, mapping)) for row, state in replay(RECORDING)]
    first = commands[0][1]
    assert not first.enable  # noise on the stick before the dead-man: nothing
    full = next(c for row, c in commands if row["code"] == "ABS_X")
    assert full.enable
    assert full.velocity_m_s[0] == pytest.approx(mapping.max_horizontal_m_s)
    assert full.yaw_rate_rad_s == pytest.approx(mapping.max_yaw_rate_rad_s, rel=1e-3)
    last = commands[-1][1]
    assert not last.enable
    assert last.velocity_m_s == (0.0, 0.0, 0.0)


class _Event:
    def __init__(self, kind: int, code: int, value: int) -> None:
        self.type, self.code, self.value = kind, code, value


class _AbsInfo:
    def __init__(self, value: int = 0) -> None:
        self.min, self.max, self.value = -32768, 32767, value


class _VanishingDevice:
    """Sends the dead-man and a full forward stick, then is unplugged (ENODEV)."""

    name = "Test Gamepad"
    path = "/dev/input/event99"

    def __init__(self, seen: asyncio.Event) -> None:
        self.seen = seen
        self.closed = False

    def capabilities(self, absinfo: bool = True) -> dict:
        return {ecodes.EV_ABS: [(ecodes.ABS_RY, _AbsInfo()), (ecodes.ABS_X, _AbsInfo())]}

    async def async_read_loop(self):
        yield _Event(ecodes.EV_KEY, ecodes.BTN_TR, 1)
        yield _Event(ecodes.EV_ABS, ecodes.ABS_RY, -32768)
        self.seen.set()
        await asyncio.sleep(0.05)
        raise OSError(19, "No such device")

    def close(self) -> None:
        self.closed = True


def test_an_unplugged_joystick_clears_to_a_hover_and_is_looked_for_again(monkeypatch) -> None:
    async def scenario() -> None:
        seen = asyncio.Event()
        devices = [_VanishingDevice(seen)]
        calls = []

        def find(selector: str):
            calls.append(selector)
            if devices:
                return devices.pop()
            raise FileNotFoundError("gone")

        monkeypatch.setattr(joystick_module, "find_device", find)
        js = Joystick("Gamepad")
        stop = asyncio.Event()
        task = asyncio.create_task(js.run(stop))
        await asyncio.wait_for(seen.wait(), 2.0)
        assert js.connected
        assert stick_command(js.state, StickMapping()).velocity_m_s[0] > 1.0
        await asyncio.sleep(0.2)
        assert not js.connected
        assert js.lost_count == 1
        assert not stick_command(js.state, StickMapping()).enable  # nothing held any more
        await asyncio.sleep(1.1)
        assert len(calls) >= 2  # it looks for the device again
        stop.set()
        await asyncio.wait_for(task, 2.0)

    asyncio.run(scenario())
