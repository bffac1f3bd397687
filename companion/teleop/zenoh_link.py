"""Teleop over Zenoh: the ground station publishes, the vehicle polls the newest message.

The vehicle's side never runs a Python callback on Zenoh's threads: the loop polls a ring
channel of one (newest wins) once per tick, which costs microseconds and takes no GIL from it.
Messages that do not decode are rejected, counted and logged at most once a second.

Only the ground station's key is obeyed. Teleop published on any other key under its parent
(``companion/teleop/**``: a second ground station, a misconfigured one, a replay) is ignored,
counted and logged, on a subscriber of its own so that it can never crowd the real one out.
Who may publish at all is Zenoh's to enforce: TLS with mutual authentication and access
control in the session's configuration file (config/zenoh/).
"""

from __future__ import annotations

import logging
import time

from ..edges.zenoh_session import zenoh_config
from .message import TeleopDecodeError, TeleopMessage, decode_teleop

log = logging.getLogger("companion.teleop")


def teleop_namespace(key: str) -> str:
    """``companion/teleop/ground`` -> ``companion/teleop/**``: where other keys are counted."""
    return key.strip("/").rsplit("/", 1)[0] + "/**"


class TeleopSubscriber:
    def __init__(
        self, mode: str, listen: list[str], connect: list[str], key: str, config_file: str = ""
    ) -> None:
        import zenoh

        self.session = zenoh.open(zenoh_config(mode, listen, connect, config_file))
        self.subscriber = self.session.declare_subscriber(key, zenoh.handlers.RingChannel(1))
        self._others = self.session.declare_subscriber(
            teleop_namespace(key), zenoh.handlers.RingChannel(64)
        )
        self.key = key
        self.received = 0
        self.rejected = 0
        self.foreign = 0
        self._last_warning: dict[str, float] = {}

    def _warn_at_most_each_second(self, event: str, fmt: str, *args: object) -> None:
        now = time.monotonic()
        if now - self._last_warning.get(event, -1e9) >= 1.0:
            self._last_warning[event] = now
            log.warning(f"event={event} {fmt}", *args)

    def _count_foreign(self) -> None:
        for _ in range(64):
            sample = self._others.try_recv()
            if sample is None:
                return
            if str(sample.key_expr) == self.key:
                continue  # the ground station's own, seen by the namespace subscriber too
            self.foreign += 1
            self._warn_at_most_each_second(
                "teleop_foreign",
                "key=%s obeyed_key=%s action=ignored foreign_total=%d",
                sample.key_expr,
                self.key,
                self.foreign,
            )

    def poll(self) -> TeleopMessage | None:
        """The newest valid message since the last poll, if any."""
        self._count_foreign()
        sample = self.subscriber.try_recv()
        if sample is None:
            return None
        try:
            message = decode_teleop(sample.payload.to_bytes())
        except TeleopDecodeError as exc:
            self.rejected += 1
            self._warn_at_most_each_second(
                "teleop_rejected",
                "key=%s error=%s rejected_total=%d",
                sample.key_expr,
                exc,
                self.rejected,
            )
            return None
        self.received += 1
        return message

    def close(self) -> None:
        self.session.close()


class TeleopPublisher:
    def __init__(
        self, mode: str, listen: list[str], connect: list[str], key: str, config_file: str = ""
    ) -> None:
        import zenoh

        self.session = zenoh.open(zenoh_config(mode, listen, connect, config_file))
        self.publisher = self.session.declare_publisher(key)
        self.seq = 0

    def put(self, message: TeleopMessage) -> None:
        self.seq += 1
        self.publisher.put(
            TeleopMessage(
                message.velocity_m_s,
                message.yaw_rate_rad_s,
                message.frame,
                message.enable,
                self.seq,
            ).encode()
        )

    def close(self) -> None:
        self.session.close()
