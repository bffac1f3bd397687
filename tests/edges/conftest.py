"""Fixtures of the edge tests."""

from __future__ import annotations

import pytest
import zenoh

from companion.edges.lidar_zenoh import zenoh_config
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
