"""The app's side of the external odometry: the forwarder built from the config, and the EKF
origin set once the odometry flows (docs/px4.md, "Flying without GPS").

PX4 holds a position only with an EKF origin; without GPS nothing gives it one. The app sets
it (SET_GPS_GLOBAL_ORIGIN, at ``origin_latitude_deg``/``origin_longitude_deg`` and altitude
0, never a real altitude: estimator_setup.origin_problem) once a second of odometry has been
forwarded, and repeats it until PX4 reports that origin back (GPS_GLOBAL_ORIGIN).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

import numpy as np

from ..edges.zenoh_session import NewestSample, rmw_zenoh_key, zenoh_config
from ..odometry import covariance
from ..odometry.forwarder import ForwarderSettings, OdometryForwarder
from ..odometry.frames import Extrinsic
from ..odometry.gate import GateSettings
from ..odometry.message import ODOMETRY_DDS_TYPE
from .estimator_setup import origin_problem

log = logging.getLogger("companion.app")

ORIGIN_AFTER_FORWARDED = 20  # samples: the odometry flows, EKF2 has started fusing it
ORIGIN_RETRY_S = 2.0
ORIGIN_TRIES = 15


def odometry_keys(section) -> list[str]:
    keys = [] if section.key is None else [section.key]
    if section.ros2_topic is not None:
        keys.append(rmw_zenoh_key(section.ros2_domain, section.ros2_topic, ODOMETRY_DDS_TYPE))
    return keys


def build_forwarder(section, send) -> OdometryForwarder:
    s = section
    settings = ForwarderSettings(
        gate=GateSettings(s.max_jump_m, s.reset_jump_m, s.quaternion_tolerance, s.use_twist),
        extrinsic=Extrinsic(np.array(s.body_rotation), np.array(s.body_translation_m)),
        pose_covariance=covariance.diagonal(s.position_std_m, s.rotation_std_rad),
        twist_covariance=covariance.diagonal(s.velocity_std_m_s, s.rate_std_rad_s),
        lost_after_s=s.lost_after_s,
    )
    return OdometryForwarder(settings, send)


class ExternalOdometry:
    """The Zenoh subscription and the forwarder's thread, started and stopped together."""

    def __init__(self, app) -> None:
        import zenoh

        s = app.settings.external_odometry
        self.forwarder = build_forwarder(s, app.link.send_vision_odometry)
        self.samples = NewestSample()
        self.keys = odometry_keys(s)
        self.session = zenoh.open(
            zenoh_config(s.zenoh_mode, s.listen, s.connect, s.zenoh_config_file)
        )
        self.subscribers = [
            self.session.declare_subscriber(key, self.samples.put) for key in self.keys
        ]
        self.forwarder.start(self.samples)
        log.info("event=odometry_forwarding keys=%s listen=%s connect=%s",
                 self.keys, s.listen, s.connect)  # fmt: skip

    def stop(self) -> None:
        for subscriber in self.subscribers:
            subscriber.undeclare()
        self.session.close()
        self.forwarder.stop()


def _origin_matches(reported, latitude_deg: float, longitude_deg: float) -> bool:
    return (
        reported is not None
        and abs(reported[0] - latitude_deg) < 2e-7
        and abs(reported[1] - longitude_deg) < 2e-7
        and abs(reported[2]) < 0.01
    )


async def set_ekf_origin(app) -> None:
    """Once the odometry flows: the EKF origin at altitude 0, until PX4 confirms it."""
    s = app.settings.external_odometry
    forwarder = app.external_odometry.forwarder
    while forwarder.forwarded < ORIGIN_AFTER_FORWARDED:
        if app.stop_event.is_set():
            return
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(app.stop_event.wait(), 0.1)
    lat, lon = s.origin_latitude_deg, s.origin_longitude_deg
    for attempt in range(1, ORIGIN_TRIES + 1):
        reported = app.link.ekf_origin
        if _origin_matches(reported, lat, lon):
            log.info("event=ekf_origin_set latitude=%.7f longitude=%.7f altitude=0 tries=%d",
                     lat, lon, attempt - 1)  # fmt: skip
            return
        problem = origin_problem(reported)
        if problem is not None:  # someone set it at a real altitude: never fly on it
            app.block_engage(problem)
            return
        try:
            await asyncio.to_thread(app.link.set_ekf_origin, lat, lon)
        except Exception as exc:
            log.warning("event=ekf_origin_failed error=%r", exc)
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(app.stop_event.wait(), ORIGIN_RETRY_S)
        if app.stop_event.is_set():
            return
    app.block_engage(f"PX4 did not confirm the EKF origin after {ORIGIN_TRIES} requests")


def tell_ground(app, now: float) -> None:
    """Once per change: the ground station hears the source lost or back."""
    if app.external_odometry is None:
        return
    forwarder = app.external_odometry.forwarder
    if forwarder.lost != app.odometry_source_lost:
        app.odometry_source_lost = forwarder.lost
        app.notices.odometry_source(now, forwarder.lost)
