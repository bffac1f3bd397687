"""Fixtures of the edge tests."""

from __future__ import annotations

import time

import pytest
import zenoh

from companion.edges.zenoh_session import zenoh_config
from companion.sim.processes import free_tcp_port


@pytest.fixture
def sessions():
    """Two real Zenoh peers on a free loopback port: the drone listens, the sensor connects."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    drone = zenoh.open(zenoh_config("peer", [endpoint], []))
    sensor = zenoh.open(zenoh_config("peer", [], [endpoint]))
    yield drone, sensor
    sensor.close()
    drone.close()


def matched_publisher(session: zenoh.Session, key: str, timeout_s: float = 20.0):
    """A publisher on ``key`` once a subscriber matches it. Zenoh drops what is put before
    the peers have met and the subscription is known, and on a busy machine that took longer
    than a fixed sleep (a CI run under load lost the one cloud a test waited for). And it
    blocks rather than drops when Zenoh's queue is congested (the default drops: on a loaded
    machine a 64 x 1024 cloud put right after a small one was lost, 1 run in 6)."""
    publisher = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    deadline = time.monotonic() + timeout_s
    while not publisher.matching_status.matching:
        if time.monotonic() > deadline:
            raise AssertionError(f"no subscriber matched {key} in {timeout_s:g} s")
        time.sleep(0.05)
    return publisher
