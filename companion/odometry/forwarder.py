"""The external-odometry forwarder: one sample at a time, as it arrives, to PX4.

A Zenoh callback only stores the newest payload (edges/zenoh_session.NewestSample, which
app/external_odometry.py subscribes); this module's thread takes it, decodes it
(message.py), checks it (gate.py), converts it (frames.py) and hands it to ``send``
(Px4Link.send_vision_odometry: MAVLink ODOMETRY). It runs beside the control loop, not in
it: the loop ticks on PX4's estimate, and EKF2 wants the odometry at its own rate and with
as little delay as can be (``EKF2_EV_DELAY`` must cover all of it: PX4 stamps the message
on arrival).

A source that stops sending (``lost_after_s`` without a forwarded sample) is logged once
and shown in the status; forwarding resumes with its next good sample. PX4 meanwhile
dead-reckons and then fails over as its parameters say; the app flies on what PX4 reports.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import covariance
from .frames import Extrinsic, VisionOdometry, to_px4
from .gate import GateSettings, OdometryGate
from .message import OdometryDecodeError, decode_odometry

log = logging.getLogger("companion.odometry")

# The first refusal of each reason is logged, then one in this many (a source gone bad
# would otherwise fill the disk at 100 Hz).
LOG_EVERY = 100


@dataclass(frozen=True)
class ForwarderSettings:
    gate: GateSettings
    extrinsic: Extrinsic
    pose_covariance: np.ndarray  # used when the source sends none (ROS axes)
    twist_covariance: np.ndarray
    lost_after_s: float = 0.2


class OdometryForwarder:
    def __init__(
        self,
        settings: ForwarderSettings,
        send: Callable[[VisionOdometry], None],
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.settings = settings
        self.send = send
        self.clock, self.wall_clock = clock, wall_clock
        self.gate = OdometryGate(settings.gate)
        self.forwarded = 0
        self.decode_errors = 0
        self.send_errors = 0
        self.defaults_used = 0
        self.last_forward_s: float | None = None
        self.lost = False
        # Source stamp to forwarding, on the wall clock (ROS stamps are the system's time):
        # meaningful where the source and this computer share a clock.
        self.latency_s: deque[float] = deque(maxlen=2000)
        self._samples = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # -- one sample -------------------------------------------------------------------------
    def handle(self, payload: bytes | memoryview) -> VisionOdometry | None:
        """Decode, check, convert and send one payload; what was sent, or None."""
        now = self.clock()
        try:
            sample = decode_odometry(payload)
        except OdometryDecodeError as exc:
            self.decode_errors += 1
            if self.decode_errors % LOG_EVERY == 1:
                log.warning("event=odometry_refused reason=decode count=%d detail=%r",
                            self.decode_errors, str(exc))  # fmt: skip
            return None
        verdict = self.gate.check(sample)
        if not verdict.accepted:
            count = self.gate.refused[verdict.reason]
            if count % LOG_EVERY == 1:
                log.warning("event=odometry_refused reason=%s count=%d detail=%r",
                            verdict.reason, count, verdict.detail)  # fmt: skip
            return None
        if verdict.reset:
            log.warning("event=odometry_reset jump_m=%.3f reset_counter=%d",
                        verdict.jump_m, self.gate.reset_counter)  # fmt: skip
        s = self.settings
        pose_cov, pose_default = covariance.carried(sample.pose_covariance, s.pose_covariance)
        twist_cov, twist_default = covariance.carried(sample.twist_covariance, s.twist_covariance)
        if pose_default or twist_default:
            self.defaults_used += 1
            if self.defaults_used == 1:
                log.warning(
                    "event=odometry_covariance_configured pose=%s twist=%s: the source sends "
                    "none, the configured one is carried to PX4", pose_default, twist_default,
                )  # fmt: skip
        vision = to_px4(sample, s.extrinsic, pose_cov, twist_cov, self.gate.reset_counter,
                        s.gate.use_twist)  # fmt: skip
        try:
            self.send(vision)
        except Exception as exc:  # a closed link; MAVSDK's result as an exception
            self.send_errors += 1
            if self.send_errors % LOG_EVERY == 1:
                log.warning("event=odometry_send_failed count=%d error=%r", self.send_errors, exc)
            return None
        self.forwarded += 1
        if self.lost:
            log.warning("event=odometry_source_back gap_s=%.2f", now - (self.last_forward_s or now))
            self.lost = False
        self.last_forward_s = now
        self.latency_s.append(self.wall_clock() - sample.stamp_s)
        return vision

    def check_lost(self) -> bool:
        """Whether the source counts as lost now (logged once when it becomes so)."""
        now = self.clock()
        last = self.last_forward_s
        if not self.lost and last is not None and now - last > self.settings.lost_after_s:
            self.lost = True
            log.warning("event=odometry_source_lost age_s=%.2f forwarded=%d: PX4 dead-reckons",
                        now - last, self.forwarded)  # fmt: skip
        return self.lost

    def report(self) -> dict:
        """For the status reply and the logs."""
        now = self.clock()
        lat = np.array(self.latency_s) if self.latency_s else None
        return {
            "forwarded": self.forwarded,
            "lost": self.lost,
            "age_s": None if self.last_forward_s is None else round(now - self.last_forward_s, 3),
            "refused": {k: v for k, v in self.gate.refused.items() if v}
            | ({"decode": self.decode_errors} if self.decode_errors else {}),
            "resets": self.gate.reset_counter,
            "covariance_configured": self.defaults_used > 0,
            "latency_ms_p50": None if lat is None else round(float(np.median(lat)) * 1e3, 1),
            "latency_ms_p99": None
            if lat is None
            else round(float(np.percentile(lat, 99)) * 1e3, 1),
        }

    # -- the thread and the subscription ----------------------------------------------------
    def start(self, samples) -> None:
        """Forward on a thread of its own what ``samples`` (a NewestSample the Zenoh
        subscribers fill: app/external_odometry.py) hands over, until ``stop``."""
        self._samples = samples
        self._thread = threading.Thread(target=self._run, name="odometry-forwarder", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            payload = self._samples.take(0.05)
            if payload is None:
                self.check_lost()
                continue
            try:
                self.handle(payload.to_bytes() if hasattr(payload, "to_bytes") else payload)
            except Exception:  # never let one sample end forwarding
                log.exception("event=odometry_forwarder_exception")
            self.check_lost()

    def stop(self) -> None:
        self._stop.set()
        if self._samples is not None:
            self._samples.close()
        if self._thread is not None:
            self._thread.join(1.0)
        log.info("event=odometry_forwarder_stopped %s",
                 " ".join(f"{k}={v}" for k, v in self.report().items()))  # fmt: skip
