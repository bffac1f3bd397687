"""Sticks to a velocity command: mode 2, deadband, expo, limits and the dead-man button.

Mode 2 (the usual RC layout): the right stick flies horizontally (up = forward, right =
right), the left stick climbs (up) and yaws (right = clockwise seen from above). Every axis
and sign is configurable, because gamepads and RC transmitters number them differently
(evdev's Y axes grow downwards, hence the default signs of -1).

Pure: the evdev edge turns raw events into a ``StickState`` of axes normalised to [-1, 1]
and pressed buttons; this module knows nothing of devices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .message import TeleopMessage


@dataclass(frozen=True)
class AxisBinding:
    code: str  # evdev name, e.g. "ABS_RY"
    sign: float = 1.0


@dataclass(frozen=True)
class StickMapping:
    forward: AxisBinding = AxisBinding("ABS_RY", -1.0)
    right: AxisBinding = AxisBinding("ABS_RX", 1.0)
    climb: AxisBinding = AxisBinding("ABS_Y", -1.0)
    yaw: AxisBinding = AxisBinding("ABS_X", 1.0)
    deadband: float = 0.08  # of full deflection, around the centre
    expo: float = 0.3  # 0 linear, 1 cubic: fine control near the centre
    max_horizontal_m_s: float = 2.0
    max_climb_m_s: float = 1.0
    max_yaw_rate_rad_s: float = 1.0
    deadman_button: str | None = "BTN_TR"  # None: no dead-man (not recommended)
    engage_button: str | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.deadband < 1.0:
            raise ValueError(f"deadband must be in [0, 1), got {self.deadband}")
        if not 0.0 <= self.expo <= 1.0:
            raise ValueError(f"expo must be in [0, 1], got {self.expo}")
        for name in ("max_horizontal_m_s", "max_climb_m_s", "max_yaw_rate_rad_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")


@dataclass
class StickState:
    axes: dict[str, float] = field(default_factory=dict)  # normalised to [-1, 1]
    buttons: set[str] = field(default_factory=set)  # pressed


def shape_axis(x: float, deadband: float, expo: float) -> float:
    """Deadband (the rest of the travel rescaled to the full range), then expo."""
    if not math.isfinite(x):
        return 0.0
    x = max(-1.0, min(1.0, x))
    magnitude = abs(x)
    if magnitude <= deadband:
        return 0.0
    y = (magnitude - deadband) / (1.0 - deadband)
    y = (1.0 - expo) * y + expo * y**3
    return math.copysign(y, x)


def stick_command(state: StickState, mapping: StickMapping, seq: int = 0) -> TeleopMessage:
    """The command the sticks give now; ``enable`` is false while the dead-man is released."""

    def axis(binding: AxisBinding) -> float:
        raw = binding.sign * state.axes.get(binding.code, 0.0)
        return shape_axis(raw, mapping.deadband, mapping.expo)

    forward, right = axis(mapping.forward), axis(mapping.right)
    norm = math.hypot(forward, right)
    if norm > 1.0:  # a diagonal is not faster than straight ahead
        forward, right = forward / norm, right / norm
    climb = axis(mapping.climb)
    enable = mapping.deadman_button is None or mapping.deadman_button in state.buttons
    h = mapping.max_horizontal_m_s
    velocity = (forward * h, right * h, -climb * mapping.max_climb_m_s)
    if not enable:
        velocity = (0.0, 0.0, 0.0)
    yaw_rate = axis(mapping.yaw) * mapping.max_yaw_rate_rad_s if enable else 0.0
    return TeleopMessage(velocity, yaw_rate, "heading", enable, seq)


def stick_mapping(s) -> StickMapping:
    """The ``teleop.joystick`` section of validated settings as a StickMapping."""
    j = s.teleop.joystick
    return StickMapping(
        forward=AxisBinding(j.forward.code, j.forward.sign),
        right=AxisBinding(j.right.code, j.right.sign),
        climb=AxisBinding(j.climb.code, j.climb.sign),
        yaw=AxisBinding(j.yaw.code, j.yaw.sign),
        deadband=j.deadband,
        expo=j.expo,
        max_horizontal_m_s=j.max_horizontal_m_s,
        max_climb_m_s=j.max_climb_m_s,
        max_yaw_rate_rad_s=j.max_yaw_rate_rad_s,
        deadman_button=j.deadman_button,
        engage_button=j.engage_button,
    )
