"""Where the operator's velocity command comes from, and when it stops counting.

One source per configuration (``teleop.source``):
  - ``operator``: the local JSON/UDP channel (simulation, tests, a local script);
  - ``zenoh``: teleop messages from the ground station on ``teleop.zenoh.key``;
  - ``joystick``: a joystick plugged into the companion computer (evdev).
No message for ``teleop.timeout_s``, the dead-man released, or the joystick gone: the command
becomes None, which the reference turns into a hover, and the log says why, once per change.
A network message can steer but never engage: only the local channel and the joystick's
engage button can.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ..core.velocity_reference import VelocityCommand
from ..teleop.mapping import StickMapping, stick_command
from ..teleop.message import TeleopMessage

log = logging.getLogger("companion.teleop")


def to_ned(message: TeleopMessage, yaw_rad: float) -> np.ndarray:
    v = np.array(message.velocity_m_s, dtype=float)
    if message.frame == "heading":
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        v[:2] = (c * v[0] - s * v[1], s * v[0] + c * v[1])
    return v


class TeleopInput:
    def __init__(
        self,
        source: str,
        timeout_s: float,
        operator=None,
        subscriber=None,
        joystick=None,
        mapping: StickMapping | None = None,
    ) -> None:
        self.source = source
        self.timeout_s = timeout_s
        self.operator = operator
        self.subscriber = subscriber
        self.joystick = joystick
        self.mapping = mapping or StickMapping()
        self._message: TeleopMessage | None = None
        self._received_s = -math.inf
        self.reason = "no_teleop_yet"
        self._engage_was_down = False

    def open(self, teleop) -> None:
        """The configured network or joystick source (``teleop`` section); the operator
        channel is the app's own. Imported here: only the source in use is loaded."""
        if teleop.source == "zenoh":
            from ..teleop.zenoh_link import TeleopSubscriber

            z = teleop.zenoh
            self.subscriber = TeleopSubscriber(z.mode, z.listen, z.connect, z.key, z.config_file)
            log.info("event=teleop_source source=zenoh key=%s", z.key)
        elif teleop.source == "joystick":
            from ..teleop.joystick import Joystick

            self.joystick = Joystick(teleop.joystick.device)
            log.info("event=teleop_source source=joystick device=%r", teleop.joystick.device)

    def command(self, now_s: float, yaw_rad: float) -> VelocityCommand | None:
        command, reason = self._command(now_s, yaw_rad)
        if reason != self.reason:
            if reason == "ok":
                log.info("event=teleop_active source=%s", self.source)
            else:
                log.warning(
                    "event=teleop_inactive source=%s reason=%s action=hover", self.source, reason
                )
            self.reason = reason
        return command

    def _command(self, now_s: float, yaw_rad: float) -> tuple[VelocityCommand | None, str]:
        if self.source == "operator":
            c = self.operator.fresh_command(now_s, self.timeout_s)
            return (c, "ok") if c is not None else (None, "timeout")
        if self.source == "zenoh":
            message = self.subscriber.poll()
            if message is not None:
                self._message, self._received_s = message, now_s
            if self._message is None:
                return None, "no_teleop_yet"
            if now_s - self._received_s > self.timeout_s:
                return None, "timeout"
            return self._from_message(self._message, now_s, yaw_rad)
        if self.source == "joystick":
            if not self.joystick.connected:
                return None, "joystick_lost"
            return self._from_message(
                stick_command(self.joystick.state, self.mapping), now_s, yaw_rad
            )
        raise AssertionError(f"unknown teleop source {self.source!r}")

    @staticmethod
    def _from_message(
        message: TeleopMessage, now_s: float, yaw_rad: float
    ) -> tuple[VelocityCommand | None, str]:
        if not message.enable:
            return None, "deadman_released"
        return VelocityCommand(to_ned(message, yaw_rad), message.yaw_rate_rad_s, now_s), "ok"

    def take_engage(self) -> bool:
        """A press (rising edge) of the joystick's engage button."""
        button = self.mapping.engage_button
        if self.source != "joystick" or button is None or not self.joystick.connected:
            self._engage_was_down = False
            return False
        down = button in self.joystick.state.buttons
        pressed = down and not self._engage_was_down
        self._engage_was_down = down
        return pressed
