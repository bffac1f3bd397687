"""The flight log: MCAP with the app's JSON records and Foxglove's own messages beside them.

JSON topics (JSON schemas; Foxglove's plot panel reads them, so do ``read_log`` and
``companion plot``):
  /control    every tick: state, odometry, reference, u_ref, u_safe, throttle, h1, h2, nu0-2,
              the intervention |u_safe - u_ref|, the velocity tracking error, the virtual
              obstacle, active and relaxed constraints, solver status, compute time, tick dt
  /obstacles  the filter's obstacle set with each point's weight in h1 and its row (sector),
              at ``flight_log.obstacle_rate_hz``
  /cloud      about once a second, the LiDAR scan in the world frame, decimated to 0.4 m
              (one point a cell: the mean of its points)
  /events     state changes, faults, teleop and perception changes (text)

With a ``FoxgloveScene`` (the app always gives one) the same records are also written as
Foxglove's schemas, protobuf-encoded by foxglove-sdk, for the 3D panel: frames, pose, path,
scan, obstacles with weights, eps sphere and virtual obstacle (``foxglove_scene.py`` lists
them). With a ``LiveServer`` every message written is also served live
(``foxglove_live.py``); with ``directory=None`` only served.

The loop only puts a tuple on a bounded queue (after the setpoint has left); a writer thread
serialises, writes, and ends the chunk in progress and fsyncs at least once a second, so that
a SIGKILL or a power cut loses at most the last second. A full queue drops messages and counts
them rather than ever blocking the loop.

A file that reaches ``max_file_bytes`` is finished and the next one begun (``...-001.mcap``),
so that one damaged file never costs a whole flight. Before each write the free space is
checked (once a second): below ``min_free_bytes`` logging stops, the file is finished, and
``problem`` says why (the app puts it in the service status and the journal). The vehicle
flies on; only the log stops.

The free-space check cannot see everything: a disk that is really full (another writer,
``min_free_mb: 0``) fails a write with ``OSError: No space left on device``. That killed the
writer thread silently, the queue filled, and ``close()`` then waited forever to put its stop
on it (issue 13, item 10). A failed write (or open, flush, sync) now stops logging the same
way, with the error as ``problem``; the thread goes on draining the queue, counting what it
drops, and ``close()`` never waits longer than its timeout.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import queue
import shutil
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .records import SCHEMAS

if TYPE_CHECKING:
    from ..config import Settings
    from .foxglove_live import LiveServer
    from .foxglove_scene import FoxgloveScene

log = logging.getLogger("companion.flight_log")

FLUSH_PERIOD_S = 1.0


def _finite_or_none(obj):
    """JSON has no inf/NaN: an empty obstacle set's h1 = inf is written as null."""
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return _finite_or_none(obj.tolist())
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    return obj


# Rows of a long array encoded per json.dumps call. json's C encoder holds the GIL for the
# whole call: one /cloud scan of 4,161 points took 15 ms in one call (and checking it for
# NaN element by element 11 ms more), and on PX4 SITL the control thread's ticks then took
# 5-23 ms instead of 1.2, five in a row, a fault and a Hold. Between calls the GIL goes to
# whoever waits for it (the loop sets a 0.1 ms switch interval).
_ROWS_PER_CALL = 128


def _json_value(value) -> str:
    if (
        isinstance(value, np.ndarray)
        and value.ndim >= 1
        and value.dtype.kind in "fiu"
        and len(value) > _ROWS_PER_CALL
        and np.isfinite(value).all()
    ):
        return (
            "["
            + ",".join(
                json.dumps(value[i : i + _ROWS_PER_CALL].tolist(), separators=(",", ":"))[1:-1]
                for i in range(0, len(value), _ROWS_PER_CALL)
            )
            + "]"
        )
    return json.dumps(_finite_or_none(value), separators=(",", ":"))


def json_record(message: dict) -> bytes:
    """``message`` as compact JSON (non-finite numbers as null), each long numeric ndarray in
    it encoded a slice of rows at a time (``_ROWS_PER_CALL``): the same bytes as one
    ``json.dumps`` of its ``tolist()``, without holding the GIL through a whole scan. (So the
    loop hands the log its big arrays as ndarrays, not lists.)"""
    items = (f"{json.dumps(str(k))}:{_json_value(v)}" for k, v in message.items())
    return ("{" + ",".join(items) + "}").encode()


class FlightLog:
    def __init__(
        self,
        directory: str | Path | None,
        prefix: str = "flight",
        max_queue: int = 4096,
        max_file_bytes: int = 512 * 1024 * 1024,
        min_free_bytes: int = 500 * 1024 * 1024,
        free_bytes: Callable[[Path], int] | None = None,
        scene: FoxgloveScene | None = None,
        live: LiveServer | None = None,
    ):
        self.scene = scene
        self.live = live
        self._specs = self._channel_specs()
        if live is not None:
            for spec in self._specs:
                live.add_channel(*spec)
        self.directory = None if directory is None else Path(directory)
        if self.directory is not None:
            self.directory.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
        self._base = f"{prefix}-{stamp}-{os.getpid()}"
        self.max_file_bytes = max_file_bytes
        self.min_free_bytes = min_free_bytes
        self._free_bytes = free_bytes or (lambda path: shutil.disk_usage(path).free)
        self.paths: list[Path] = []
        self.problem: str | None = None  # why logging stopped, if it did
        self._file = None
        self._writer = None
        self._channels: dict[str, int] = {}
        self._queue: queue.Queue = queue.Queue(maxsize=max_queue)
        self.dropped = 0
        self.written = 0
        self._scene_failed = False
        self._closed = False
        if self.directory is not None and self._enough_space():
            self._open_file()
        self._thread = threading.Thread(target=self._run, name="flight-log", daemon=True)
        self._thread.start()

    @property
    def path(self) -> Path | None:
        """The file being written (the last one, once logging has stopped)."""
        return self.paths[-1] if self.paths else None

    def _open_file(self) -> None:
        from mcap.writer import Writer

        suffix = f"-{len(self.paths):03d}" if self.paths else ""
        path = self.directory / f"{self._base}{suffix}.mcap"
        self._file = open(path, "wb")  # noqa: SIM115 - owned by the writer thread
        self._writer = Writer(self._file, chunk_size=256 * 1024)
        self._writer.start(profile="", library="companion")
        self._channels = {}
        for topic, name, encoding, data, message_encoding in self._specs:
            schema_id = self._writer.register_schema(name=name, encoding=encoding, data=data)
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=message_encoding, schema_id=schema_id
            )
        self._writer.flush()
        self.paths.append(path)
        log.info("event=flight_log_open path=%s", path)

    def _channel_specs(self) -> list[tuple[str, str, str, bytes, str]]:
        """(topic, schema name, schema encoding, schema, message encoding) of every channel:
        the JSON topics, then Foxglove's (their schemas as foxglove-sdk gives them)."""
        specs = [
            (topic, schema["title"], "jsonschema", json.dumps(schema).encode(), "json")
            for topic, schema in SCHEMAS.items()
        ]
        if self.scene is not None:
            from .foxglove_scene import TOPICS

            for topic, message_type in TOPICS.items():
                schema = message_type.get_schema()
                specs.append((topic, schema.name, schema.encoding, schema.data, "protobuf"))
        return specs

    def _finish_file(self) -> None:
        if self._writer is None:
            return
        self._writer.finish()
        self._file.flush()
        with contextlib.suppress(OSError):
            os.fsync(self._file.fileno())
        self._file.close()
        self._writer = self._file = None

    def _enough_space(self) -> bool:
        try:
            free = self._free_bytes(self.directory)
        except OSError as exc:
            free, why = 0, f"cannot read the free space: {exc}"
        else:
            why = (
                f"stopped: {free / 1e6:.0f} MB free on {self.directory}, "
                f"below flight_log.min_free_mb ({self.min_free_bytes / 1e6:.0f} MB)"
            )
        if free >= self.min_free_bytes:
            return True
        if self.problem is None:
            self.problem = why
            log.error("event=flight_log_stopped reason=%r", why)
        return False

    def put(self, topic: str, t_s: float, message: dict) -> None:
        """From the loop: never blocks; a full queue drops and counts."""
        try:
            self._queue.put_nowait((topic, t_s, message))
        except queue.Full:
            self.dropped += 1

    def event(self, t_s: float, name: str, **detail) -> None:
        self.put("/events", t_s, {"t_s": t_s, "event": name, "detail": detail})

    def _run(self) -> None:
        last_flush = time.monotonic()
        while True:
            try:
                item = self._queue.get(timeout=0.2)
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            try:
                last_flush = self._write(item, last_flush)
            except Exception as exc:  # a full disk, an I/O error, a bug: the log stops
                self._stop_on_error(exc)
        try:
            self._finish_file()
        except Exception as exc:
            self._stop_on_error(exc)

    def _write(self, item, last_flush: float) -> float:
        if item is not None:
            topic, t_s, message = item
            ns = int(t_s * 1e9)
            data = json_record(message)
            self._emit(topic, ns, data)
            for fox_topic, fox_data in self._foxglove(topic, t_s, message):
                self._emit(fox_topic, ns, fox_data)
            if self._writer is not None:
                self.written += 1
            elif self.directory is not None:
                self.dropped += 1  # logging has stopped (disk space, a write error)
        now = time.monotonic()
        if now - last_flush >= FLUSH_PERIOD_S and self._writer is not None:
            last_flush = now
            self._flush()
            if not self._enough_space():
                self._finish_file()
            elif self._file.tell() >= self.max_file_bytes:
                self._finish_file()
                self._open_file()
        return last_flush

    def _emit(self, topic: str, ns: int, data: bytes) -> None:
        if self._writer is not None:
            self._writer.add_message(self._channels[topic], ns, data, ns)
        if self.live is not None:
            try:
                self.live.log(topic, data, ns)
            except Exception as exc:  # the live view is never worth the file
                self.live = None
                log.error("event=foxglove_live_stopped reason=%r", f"{type(exc).__name__}: {exc}")

    def _foxglove(self, topic: str, t_s: float, message: dict) -> list[tuple[str, bytes]]:
        """Foxglove's messages for one record, encoded; a converter error costs only those
        (it is logged once and the JSON record is still written)."""
        if self.scene is None:
            return []
        try:
            return [(name, m.encode()) for name, m in self.scene.messages(topic, t_s, message)]
        except Exception as exc:
            if not self._scene_failed:
                self._scene_failed = True
                log.error("event=foxglove_scene_error topic=%s error=%r", topic, exc)
            return []

    def _stop_on_error(self, exc: Exception) -> None:
        """Stop logging after a failed write: say why, let go of the file, keep draining."""
        why = f"stopped: writing {self.path} failed: {type(exc).__name__}: {exc}"
        if self.problem is None:
            self.problem = why
            log.error("event=flight_log_stopped reason=%r", why)
        file, self._writer, self._file = self._file, None, None
        if file is not None:
            with contextlib.suppress(Exception):
                file.close()  # may fail too (its buffer cannot be written): what is on disk stays

    def _flush(self) -> None:
        self._writer.flush()  # ends the chunk in progress: readable up to here
        with contextlib.suppress(OSError):
            os.fsync(self._file.fileno())

    def close(self, timeout_s: float = 5.0) -> None:
        if self._closed:
            return
        self._closed = True
        deadline = time.monotonic() + timeout_s
        try:
            self._queue.put(_STOP, timeout=timeout_s)
        except queue.Full:
            log.error("event=flight_log_close_timeout reason='the writer does not drain'")
        self._thread.join(max(0.0, deadline - time.monotonic()))
        if self._thread.is_alive():
            log.error("event=flight_log_close_timeout timeout_s=%g", timeout_s)
        self.dropped += self._queue.qsize()  # never written
        if self.live is not None:
            with contextlib.suppress(Exception):
                self.live.close()
        log.info(
            "event=flight_log_closed path=%s messages=%d dropped=%d",
            self.path,
            self.written,
            self.dropped,
        )


_STOP = object()


def open_flight_log(settings: Settings) -> FlightLog:
    """The flight log with Foxglove's messages, and the live server when configured."""
    from .foxglove_scene import FoxgloveScene

    fl, live_settings = settings.flight_log, settings.foxglove_live
    live = None
    if live_settings.enabled:
        from .foxglove_live import LiveServer

        live = LiveServer(live_settings.host, live_settings.port)
    return FlightLog(
        fl.directory or None,
        max_file_bytes=int(fl.max_file_mb * 1e6),
        min_free_bytes=int(fl.min_free_mb * 1e6),
        scene=FoxgloveScene(settings.cbf.eps_m),
        live=live,
    )


def read_log(path: str | Path) -> dict[str, list[dict]]:
    """Every JSON message of a flight log, by topic, in the order written (Foxglove's
    protobuf topics beside them are for Foxglove; ``read_foxglove`` decodes those).

    Read as a stream from the start rather than through the summary at the end, so that a
    log cut short (SIGKILL, power loss) reads up to its last complete chunk.
    """
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    out: dict[str, list[dict]] = {topic: [] for topic in SCHEMAS}
    topics: dict[int, str] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel) and record.message_encoding == "json":
                    topics[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in topics:
                    out.setdefault(topics[record.channel_id], []).append(json.loads(record.data))
        except Exception as exc:  # a truncated tail: keep what was complete
            log.warning("event=flight_log_truncated path=%s error=%s", path, exc)
    return out
