"""The flight log: MCAP with JSON messages and JSON schemas, which Foxglove opens as it is.

Topics:
  /control    every tick: state, odometry, reference, u_ref, u_safe, throttle, h1, h2, nu0-2,
              active and relaxed constraints, solver status, compute time
  /obstacles  the filter's obstacle set, at ``flight_log.obstacle_rate_hz``
  /cloud      about once a second, the LiDAR scan in the world frame, decimated to 0.4 m
  /events     state changes, faults, teleop and perception changes (text)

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

log = logging.getLogger("companion.flight_log")

FLUSH_PERIOD_S = 1.0

_NUM = {"type": "number"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_VEC4 = {"type": "array", "items": _NUM, "minItems": 4, "maxItems": 4}
SCHEMAS: dict[str, dict] = {
    "/control": {
        "title": "companion.Control",
        "type": "object",
        "properties": {
            "t_s": _NUM,
            "state": {"type": "string"},
            "predicted": {"type": "boolean"},  # the state is model (9)'s prediction
            "odometry_age_s": _NUM,
            "position_ned_m": _VEC3,
            "velocity_ned_m_s": _VEC3,  # what the app flies on (velocity_estimate.py)
            "velocity_bias_ned_m_s": _VEC3,  # its correction of PX4's velocity
            "R_body_to_ned": {"type": "array", "items": _NUM},
            "reference_velocity_ned_m_s": _VEC3,
            "command_velocity_ned_m_s": {"type": ["array", "null"], "items": _NUM},
            "u_ref": _VEC4,
            "u_safe": _VEC4,
            "throttle": _NUM,
            "thrust_estimate_n": _NUM,
            "hover_throttle": _NUM,
            "disturbance_ned_m_s2": _VEC3,
            "h1": _NUM,
            "h2": _NUM,
            "nu0_min": _NUM,
            "nu1_min": _NUM,
            "nu2_min": _NUM,
            "active": {"type": "array", "items": {"type": "string"}},
            "relaxed": {"type": "array", "items": {"type": "string"}},
            "solver_status": {"type": "string"},
            "compute_us": _NUM,
            "n_obstacles": {"type": "integer"},
        },
    },
    "/obstacles": {
        "title": "companion.Obstacles",
        "type": "object",
        "properties": {"t_s": _NUM, "points_ned_m": {"type": "array", "items": _VEC3}},
    },
    "/cloud": {
        "title": "companion.Cloud",
        "type": "object",
        "properties": {
            "t_s": _NUM,
            "scan_stamp_s": _NUM,
            "points_ned_m": {"type": "array", "items": _VEC3},
        },
    },
    "/events": {
        "title": "companion.Event",
        "type": "object",
        "properties": {"t_s": _NUM, "event": {"type": "string"}, "detail": {"type": "object"}},
    },
}


def _finite_or_none(obj):
    """JSON has no inf/NaN: an empty obstacle set's h1 = inf is written as null."""
    if isinstance(obj, float):
        return obj if obj == obj and abs(obj) != float("inf") else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_or_none(v) for v in obj]
    return obj


class FlightLog:
    def __init__(
        self,
        directory: str | Path,
        prefix: str = "flight",
        max_queue: int = 4096,
        max_file_bytes: int = 512 * 1024 * 1024,
        min_free_bytes: int = 500 * 1024 * 1024,
        free_bytes: Callable[[Path], int] | None = None,
    ):
        self.directory = Path(directory)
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
        self._closed = False
        if self._enough_space():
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
        for topic, schema in SCHEMAS.items():
            schema_id = self._writer.register_schema(
                name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
        self._writer.flush()
        self.paths.append(path)
        log.info("event=flight_log_open path=%s", path)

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
        if item is not None and self._writer is None:
            self.dropped += 1  # logging has stopped (disk space, a write error)
        elif item is not None:
            topic, t_s, message = item
            data = json.dumps(_finite_or_none(message), separators=(",", ":")).encode()
            ns = int(t_s * 1e9)
            self._writer.add_message(self._channels[topic], ns, data, ns)
            self.written += 1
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
        log.info(
            "event=flight_log_closed path=%s messages=%d dropped=%d",
            self.path,
            self.written,
            self.dropped,
        )


_STOP = object()


def read_log(path: str | Path) -> dict[str, list[dict]]:
    """Every message of a flight log, by topic, in the order written.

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
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in topics:
                    out.setdefault(topics[record.channel_id], []).append(json.loads(record.data))
        except Exception as exc:  # a truncated tail: keep what was complete
            log.warning("event=flight_log_truncated path=%s error=%s", path, exc)
    return out
