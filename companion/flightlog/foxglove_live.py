"""The flight log's channels served live over Foxglove's WebSocket protocol (foxglove-sdk).

Off by default (``foxglove_live.enabled``), bound to the loopback unless ``host`` says
otherwise. The server is a window, never a way in: it is started with no capabilities, so a
client can neither publish (no ``clientPublish``), call services, nor read or set
parameters; it can only subscribe. Whatever a client sends that is not a subscription is
refused by the SDK and reaches nothing of the app.

The flight log's writer thread hands it every message it writes, already encoded (the same
bytes the MCAP file gets), so a live viewer sees exactly what the log holds. Nothing here
runs in the loop: the loop's only cost is the queue ``put`` it already pays for the log. The
SDK's server sends from its own (Rust) threads and keeps a bounded backlog per client, so a
slow or stalled client costs its own messages, not the writer's time.
"""

from __future__ import annotations

import logging

import foxglove

log = logging.getLogger("companion.foxglove_live")


class LiveServer:
    """A Foxglove WebSocket server on its own context: only the flight log's channels."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "companion"):
        self.context = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._server = foxglove.start_server(
            name=name,
            host=host,
            port=port,
            capabilities=[],  # subscribe only: no publishing, services, parameters
            context=self.context,
            message_backlog_size=256,
        )
        self.port = self._server.port
        log.info("event=foxglove_live_started host=%s port=%d", host, self.port)

    def add_channel(self, topic: str, schema_name: str, schema_encoding: str,
                    schema_data: bytes, message_encoding: str) -> None:  # fmt: skip
        if topic in self._channels:
            return
        schema = foxglove.Schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        self._channels[topic] = foxglove.Channel(
            topic, schema=schema, message_encoding=message_encoding, context=self.context
        )

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(data, log_time=log_time_ns)

    def close(self) -> None:
        try:
            self._server.stop()
        finally:
            for channel in self._channels.values():
                channel.close()
            log.info("event=foxglove_live_stopped port=%d", self.port)
