"""Odometry-to-setpoint latency measured on the wire: the loopback's packets, stamped by the
kernel, the same way for the mock and for PX4 SITL.

A packet socket (``AF_PACKET`` on ``lo``, root or CAP_NET_RAW) sees every UDP datagram
between the autopilot's port and the app's. MAVLink 2 frames are read from each payload:
ODOMETRY (331) from the autopilot, SET_ATTITUDE_TARGET (82) from the app. A setpoint's
latency is its arrival minus the newest ODOMETRY's before it. MAVSDK re-sends the last
setpoint at 20 Hz by itself: a setpoint whose rates and thrust are bit-identical to the
previous one is such a resend, and left out.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
from dataclasses import dataclass, field

import numpy as np

ETH_P_ALL = 0x0003
PACKET_OUTGOING = 4
SO_TIMESTAMPNS = 35
MSG_ODOMETRY, MSG_SET_ATTITUDE_TARGET = 331, 82


def mavlink2_frames(payload: bytes):
    """(msg_id, message payload) of each MAVLink 2 frame in a datagram."""
    i = 0
    while i + 10 <= len(payload):
        if payload[i] != 0xFD:
            i += 1
            continue
        length, incompat = payload[i + 1], payload[i + 2]
        msg_id = payload[i + 7] | (payload[i + 8] << 8) | (payload[i + 9] << 16)
        body = payload[i + 10 : i + 10 + length]
        yield msg_id, body
        i += 10 + length + 2 + (13 if incompat & 0x01 else 0)


@dataclass
class WireStats:
    latencies_s: list[float] = field(default_factory=list)
    setpoint_times_s: list[float] = field(default_factory=list)
    odometry_times_s: list[float] = field(default_factory=list)
    resends: int = 0
    # Every new setpoint's body rates (rad/s) and thrust, as they crossed the wire.
    setpoints: list[tuple[float, float, float, float]] = field(default_factory=list)


class WireTap:
    """Taps ``lo`` for the datagrams to and from the app's MAVLink port (``udpin``)."""

    def __init__(self, app_port: int) -> None:
        self.app_port = app_port
        self.stats = WireStats()
        self._last_odometry: float | None = None
        self._last_setpoint: bytes | None = None
        self._lock = threading.Lock()
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
        self.sock.bind(("lo", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.sock.settimeout(0.2)
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="wire-tap", daemon=True)
        self._thread.start()

    def reset(self) -> None:
        with self._lock:
            self.stats = WireStats()

    def _run(self) -> None:
        while not self._stop:
            try:
                data, anc, _flags, addr = self.sock.recvmsg(65535, 64)
            except (TimeoutError, OSError):
                continue
            if addr[2] == PACKET_OUTGOING:  # the loopback shows each packet twice
                continue
            stamp = None
            for level, kind, value in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = struct.unpack("qq", value[:16])
                    stamp = sec + nsec * 1e-9
            if stamp is not None:
                self._packet(data, stamp)

    def _packet(self, frame: bytes, stamp: float) -> None:
        # Ethernet header (14, zeros on lo), IPv4 (IHL words), UDP (8).
        if len(frame) < 42 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
            return
        ihl = (frame[14] & 0x0F) * 4
        udp = 14 + ihl
        src, dst = struct.unpack("!HH", frame[udp : udp + 4])
        if self.app_port not in (src, dst):
            return
        from_autopilot = dst == self.app_port
        with self._lock:
            for msg_id, body in mavlink2_frames(frame[udp + 8 :]):
                if from_autopilot and msg_id == MSG_ODOMETRY:
                    self._last_odometry = stamp
                    self.stats.odometry_times_s.append(stamp)
                elif not from_autopilot and msg_id == MSG_SET_ATTITUDE_TARGET:
                    rates_thrust = body.ljust(40, b"\0")[20:36]
                    if rates_thrust == self._last_setpoint:
                        self.stats.resends += 1
                        continue
                    self._last_setpoint = rates_thrust
                    self.stats.setpoints.append(struct.unpack("<4f", rates_thrust))
                    self.stats.setpoint_times_s.append(stamp)
                    if self._last_odometry is not None:
                        self.stats.latencies_s.append(stamp - self._last_odometry)

    def summary(self) -> dict:
        with self._lock:
            s = self.stats
            lat = np.array(s.latencies_s) * 1e3
            odo = np.diff(np.array(s.odometry_times_s)) * 1e3
            sp = np.diff(np.array(s.setpoint_times_s)) * 1e3
        return {
            "latency_ms": _pct(lat),
            "odometry_interval_ms": _pct(odo),
            "setpoint_interval_ms": _pct(sp),
            "odometry_gaps_over_50ms": int(np.sum(odo > 50.0)),
            "mavsdk_resends": s.resends,
        }

    def setpoints(self) -> np.ndarray:
        """(N, 4): roll, pitch, yaw rate (rad/s) and thrust (0..1) of each new setpoint."""
        with self._lock:
            return np.array(self.stats.setpoints, dtype=float).reshape(-1, 4)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=1.0)
        with contextlib.suppress(OSError):
            self.sock.close()


def _pct(a: np.ndarray) -> dict:
    if not a.size:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    return {
        "count": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }
