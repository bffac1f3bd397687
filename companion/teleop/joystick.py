"""A Linux joystick through evdev (asyncio-native), chosen by device path or by name.

``StickDecoder`` turns input events into a ``StickState``; it is fed by the device here and by
recorded events in the tests. ``Joystick`` finds the device, reads it, and, when it vanishes
(unplugged, permissions, a driver reset), clears the state so that the command becomes a
hover, says so in the log, and looks for the device again every second.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from .mapping import StickState

log = logging.getLogger("companion.joystick")


class StickDecoder:
    def __init__(self, ranges: dict[str, tuple[int, int]]) -> None:
        """``ranges``: raw (min, max) of each absolute axis, by evdev name."""
        self.ranges = ranges
        self.state = StickState()

    def apply(self, kind: str, code: str, value: int) -> None:
        if kind == "EV_ABS":
            lo, hi = self.ranges.get(code, (-32768, 32767))
            half = (hi - lo) / 2.0
            if half <= 0:
                return
            self.state.axes[code] = max(-1.0, min(1.0, (value - (lo + hi) / 2.0) / half))
        elif kind == "EV_KEY":
            if value:  # 1 pressed, 2 autorepeat
                self.state.buttons.add(code)
            else:
                self.state.buttons.discard(code)

    def clear(self) -> None:
        self.state = StickState()


def _name(table: dict, code: int) -> str:
    name = table.get(code, str(code))
    return name[0] if isinstance(name, list | tuple) else name


def find_device(selector: str):
    """An evdev InputDevice: ``selector`` is a path (/dev/input/...) or part of a name."""
    import evdev

    if selector.startswith("/"):
        return evdev.InputDevice(selector)
    for path in evdev.list_devices():
        with contextlib.suppress(OSError):
            device = evdev.InputDevice(path)
            if selector.lower() in device.name.lower():
                return device
            device.close()
    raise FileNotFoundError(f"no input device whose name contains {selector!r}")


class Joystick:
    def __init__(self, selector: str, on_change: Callable[[StickState], None] | None = None):
        self.selector = selector
        self.on_change = on_change
        self.decoder = StickDecoder({})
        self.connected = False
        self.lost_count = 0

    @property
    def state(self) -> StickState:
        return self.decoder.state

    async def run(self, stop: asyncio.Event) -> None:
        import evdev
        from evdev import ecodes

        reported_absent = False
        while not stop.is_set():
            try:
                device = find_device(self.selector)
            except OSError as exc:
                if not reported_absent:
                    log.warning("event=joystick_absent selector=%r error=%s", self.selector, exc)
                    reported_absent = True
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(stop.wait(), 1.0)
                continue
            reported_absent = False
            ranges = {
                _name(ecodes.ABS, code): (info.min, info.max)
                for code, info in device.capabilities(absinfo=True).get(ecodes.EV_ABS, [])
            }
            self.decoder = StickDecoder(ranges)
            for code, info in device.capabilities(absinfo=True).get(ecodes.EV_ABS, []):
                self.decoder.apply("EV_ABS", _name(ecodes.ABS, code), info.value)
            self.connected = True
            log.info("event=joystick_connected name=%r path=%s", device.name, device.path)
            try:
                async for event in device.async_read_loop():
                    if event.type == ecodes.EV_ABS:
                        self.decoder.apply("EV_ABS", _name(ecodes.ABS, event.code), event.value)
                    elif event.type == ecodes.EV_KEY:
                        name = _name(ecodes.BTN, event.code)
                        if name == str(event.code):
                            name = _name(ecodes.KEY, event.code)
                        self.decoder.apply("EV_KEY", name, event.value)
                    else:
                        continue
                    if self.on_change is not None:
                        self.on_change(self.decoder.state)
                    if stop.is_set():
                        break
            except (OSError, evdev.EvdevError) as exc:
                self.lost_count += 1
                log.error("event=joystick_lost error=%s action=hover", exc)
            finally:
                self.connected = False
                self.decoder.clear()  # nothing held: no stick, no dead-man, a hover
                with contextlib.suppress(OSError):
                    device.close()
