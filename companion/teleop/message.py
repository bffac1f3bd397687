"""The teleop message: one velocity command, as JSON on a Zenoh key.

    {"seq": 12, "frame": "heading", "velocity_m_s": [1.0, 0.0, -0.2],
     "yaw_rate_rad_s": 0.1, "enable": true}

``frame`` is ``ned`` (north, east, down) or ``heading`` (forward, right, down in the frame of
the vehicle's heading: what a pilot's sticks mean). Down is positive, so a climb is negative.
``enable`` false is the dead-man released: the vehicle hovers. The receiver stamps arrival
itself; a sender's clock is never trusted for freshness.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Literal

MAX_SPEED_M_S = 20.0
MAX_YAW_RATE_RAD_S = 5.0
MAX_MESSAGE_BYTES = 1024

Frame = Literal["ned", "heading"]


class TeleopDecodeError(ValueError):
    """A teleop message that is not one; it never reaches the loop."""


@dataclass(frozen=True)
class TeleopMessage:
    velocity_m_s: tuple[float, float, float]
    yaw_rate_rad_s: float = 0.0
    frame: Frame = "heading"
    enable: bool = True
    seq: int = 0

    def encode(self) -> bytes:
        return json.dumps(
            {
                "seq": self.seq,
                "frame": self.frame,
                "velocity_m_s": list(self.velocity_m_s),
                "yaw_rate_rad_s": self.yaw_rate_rad_s,
                "enable": self.enable,
            }
        ).encode()


def _finite(value: object, name: str, limit: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TeleopDecodeError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:  # an integer with hundreds of digits
        raise TeleopDecodeError(f"{name} must be within +-{limit:g}") from None
    if not math.isfinite(x) or abs(x) > limit:
        raise TeleopDecodeError(f"{name} must be finite and within +-{limit:g}, got {value!r}")
    return x


def decode_teleop(payload: bytes) -> TeleopMessage:
    if len(payload) > MAX_MESSAGE_BYTES:
        raise TeleopDecodeError(f"{len(payload)} bytes is not a teleop message")
    try:
        data = json.loads(payload)
    except (UnicodeDecodeError, ValueError) as exc:
        raise TeleopDecodeError(f"not JSON: {exc}") from None
    except RecursionError:  # "[[[[..." a thousand deep fits in the size limit
        raise TeleopDecodeError("JSON nested too deep") from None
    if not isinstance(data, dict):
        raise TeleopDecodeError("a teleop message is a JSON object")
    unknown = set(data) - {"seq", "frame", "velocity_m_s", "yaw_rate_rad_s", "enable"}
    if unknown:
        raise TeleopDecodeError(f"unknown fields {sorted(unknown)}")
    frame = data.get("frame", "heading")
    if frame not in ("ned", "heading"):
        raise TeleopDecodeError(f"frame must be 'ned' or 'heading', got {frame!r}")
    v = data.get("velocity_m_s")
    if not isinstance(v, list) or len(v) != 3:
        raise TeleopDecodeError(f"velocity_m_s must be 3 numbers, got {v!r}")
    velocity = tuple(_finite(x, "velocity_m_s", MAX_SPEED_M_S) for x in v)
    yaw_rate = _finite(data.get("yaw_rate_rad_s", 0.0), "yaw_rate_rad_s", MAX_YAW_RATE_RAD_S)
    enable = data.get("enable", True)
    if not isinstance(enable, bool):
        raise TeleopDecodeError(f"enable must be true or false, got {enable!r}")
    seq = data.get("seq", 0)
    if isinstance(seq, bool) or not isinstance(seq, int):
        raise TeleopDecodeError(f"seq must be an integer, got {seq!r}")
    return TeleopMessage(velocity, yaw_rate, frame, enable, seq)  # type: ignore[arg-type]
