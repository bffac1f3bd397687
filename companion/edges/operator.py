"""The local operator channel: JSON datagrams on a loopback UDP port.

    {"cmd": "engage"}                                   request Offboard (operator mode)
    {"cmd": "velocity", "ned": [n, e, d], "yaw_rate": r} velocity command (m/s, rad/s)
    {"cmd": "status"}                                   the app's state, answered as JSON
    {"cmd": "loop_stats", "reset": bool}                timing of the loop since the last reset

Anything else, or malformed JSON, is refused with an error reply and counted; it never
reaches the control loop. The joystick and the remote teleop plug in here later.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from collections.abc import Callable

import numpy as np

from ..core.velocity_reference import VelocityCommand

log = logging.getLogger("companion.operator")

# A request is a line of JSON; anything longer is refused before it is parsed.
MAX_REQUEST_BYTES = 4096


class OperatorChannel(asyncio.DatagramProtocol):
    def __init__(
        self,
        status: Callable[[], dict],
        allow_fault_injection: bool = False,
        loop_stats: Callable[[bool], dict] | None = None,
        allow_engage: bool = True,
        allow_steer: bool = True,
    ) -> None:
        self._loop_stats = loop_stats
        # False on a vehicle link: no network message alone may engage (config/rules.py), and
        # this channel, which has no authentication, does not steer either: status only.
        self.allow_engage = allow_engage
        self.allow_steer = allow_steer
        self.allow_fault_injection = allow_fault_injection
        self.stall_request_s = 0.0
        self.exception_requested = False
        self.slow_ticks: tuple[float, int] = (0.0, 0)
        self.engage_requested = False
        self.command: VelocityCommand | None = None
        self.rejected = 0
        self._status = status
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        try:
            if len(data) > MAX_REQUEST_BYTES:
                raise ValueError(f"{len(data)} bytes is not a request")
            try:
                request = json.loads(data)
            except RecursionError:  # "[[[[..." nested a thousand deep
                raise ValueError("JSON nested too deep") from None
            reply = self._handle(request)
        except (ValueError, TypeError, KeyError) as exc:
            self.rejected += 1
            log.warning("event=operator_rejected from=%s error=%s", addr, exc)
            reply = {"ok": False, "error": str(exc)}
        except Exception as exc:  # a bug of ours: answered and counted, never unhandled
            self.rejected += 1
            log.exception("event=operator_error from=%s", addr)
            reply = {"ok": False, "error": f"internal error: {type(exc).__name__}"}
        if self.transport is not None:
            self.transport.sendto(json.dumps(reply).encode(), addr)

    def _handle(self, request: object) -> dict:
        if not isinstance(request, dict):
            raise ValueError("a request is a JSON object")
        cmd = request.get("cmd")
        if cmd == "engage":
            if not self.allow_engage:
                raise ValueError(
                    "engage over the network is refused on a vehicle link: use the joystick's "
                    "engage button or the pilot's Offboard switch"
                )
            self.engage_requested = True
            log.info("event=engage_requested")
            return {"ok": True}
        if cmd == "velocity":
            if not self.allow_steer:
                raise ValueError(
                    "velocity over the operator channel is refused on a vehicle link (it has "
                    "no authentication): steer with the joystick or Zenoh teleop"
                )
            if "ned" not in request:
                raise ValueError("velocity needs 'ned': [north, east, down] in m/s")
            ned = np.array(request["ned"], dtype=float)
            yaw_rate = float(request.get("yaw_rate", 0.0))
            if ned.shape != (3,) or not np.isfinite(ned).all() or not math.isfinite(yaw_rate):
                raise ValueError(f"velocity must be 3 finite numbers: {request['ned']}")
            self.command = VelocityCommand(ned, yaw_rate, time.monotonic())
            return {"ok": True}
        if cmd == "status":
            return {"ok": True, **self._status()}
        if cmd == "loop_stats" and self._loop_stats is not None:
            return {"ok": True, **self._loop_stats(bool(request.get("reset", False)))}
        if cmd == "inject_stall":
            if not self.allow_fault_injection:
                raise ValueError("fault injection is disabled in this configuration")
            self.stall_request_s = float(request["seconds"])
            log.warning("event=stall_injected seconds=%.3f", self.stall_request_s)
            return {"ok": True}
        if cmd == "inject_slow_ticks":
            if not self.allow_fault_injection:
                raise ValueError("fault injection is disabled in this configuration")
            self.slow_ticks = (float(request["seconds_per_tick"]), int(request["ticks"]))
            return {"ok": True}
        if cmd == "inject_exception":
            if not self.allow_fault_injection:
                raise ValueError("fault injection is disabled in this configuration")
            self.exception_requested = True
            return {"ok": True}
        raise ValueError(f"unknown cmd {cmd!r}")

    def fresh_command(self, now_s: float, timeout_s: float) -> VelocityCommand | None:
        c = self.command
        if c is None or now_s - c.received_s > timeout_s:
            return None
        return c

    def take_engage(self) -> bool:
        requested, self.engage_requested = self.engage_requested, False
        return requested
