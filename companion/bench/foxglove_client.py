"""A Foxglove WebSocket client that subscribes to every channel, as Foxglove's app would.

For ``companion bench loop --foxglove`` (a viewer attached while the loop is measured) and the
tests of the live server. Speaks the SDK's subprotocol ``foxglove.sdk.v1``: JSON ``serverInfo``
and ``advertise``, then binary message data frames (opcode 1, subscription id u32, log time
u64, payload), all little-endian.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from dataclasses import dataclass, field

from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01


@dataclass
class Received:
    server_info: dict | None = None
    channels: dict[int, dict] = field(default_factory=dict)  # channel id -> advertisement
    statuses: list[dict] = field(default_factory=list)
    # topic -> [(log time ns, payload)]; only the first ``keep`` of each kept
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    bytes: int = 0


class FoxgloveSubscriber:
    """Connects, subscribes to every channel advertised (``topics`` to limit), and records
    what arrives on a thread of its own until ``close``."""

    def __init__(self, url: str, topics: set[str] | None = None, keep: int = 50):
        self.received = Received()
        self._topics, self._keep = topics, keep
        self._lock = threading.Lock()
        self._subscriptions: dict[int, str] = {}
        self._ws = None
        self._error: BaseException | None = None
        opened = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(url, opened), name="foxglove-client", daemon=True
        )
        self._thread.start()
        opened.wait(15.0)
        if self._ws is None:
            raise ConnectionError(f"cannot connect to {url}: {self._error!r}")

    def send(self, message: dict | bytes) -> None:
        self._ws.send(message if isinstance(message, bytes) else json.dumps(message))

    def wait_for(self, topic: str, count: int = 1, timeout_s: float = 10.0) -> list:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self.received.counts.get(topic, 0) >= count:
                    return list(self.received.messages[topic])
            time.sleep(0.02)
        raise TimeoutError(f"{count} messages on {topic} within {timeout_s} s")

    def _run(self, url: str, opened: threading.Event) -> None:
        try:
            with connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10, max_size=None) as ws:
                self._ws = ws
                opened.set()
                for frame in ws:
                    if isinstance(frame, str):
                        self._on_json(json.loads(frame))
                    elif frame and frame[0] == MESSAGE_DATA:
                        self._on_data(frame)
        except Exception as exc:  # closed by either side: what arrived stays in ``received``
            self._error = exc
        finally:
            opened.set()

    def _on_json(self, message: dict) -> None:
        op = message.get("op")
        with self._lock:
            if op == "serverInfo":
                self.received.server_info = message
            elif op == "status":
                self.received.statuses.append(message)
            elif op == "advertise":
                subscribe = []
                for channel in message["channels"]:
                    self.received.channels[channel["id"]] = channel
                    if self._topics is None or channel["topic"] in self._topics:
                        sub_id = len(self._subscriptions) + 1
                        self._subscriptions[sub_id] = channel["topic"]
                        subscribe.append({"id": sub_id, "channelId": channel["id"]})
                if subscribe:
                    self.send({"op": "subscribe", "subscriptions": subscribe})

    def _on_data(self, frame: bytes) -> None:
        sub_id, log_time_ns = struct.unpack_from("<IQ", frame, 1)
        payload = frame[13:]
        with self._lock:
            topic = self._subscriptions.get(sub_id)
            if topic is None:
                return
            self.received.bytes += len(frame)
            self.received.counts[topic] = self.received.counts.get(topic, 0) + 1
            kept = self.received.messages.setdefault(topic, [])
            if len(kept) < self._keep:
                kept.append((log_time_ns, payload))

    def close(self) -> None:
        if self._ws is not None:
            self._ws.close()
        self._thread.join(5.0)
