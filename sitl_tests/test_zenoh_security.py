"""The drone listens on a network: mutual TLS and access control (config/zenoh/*.json5, with
certificates from `companion make-certs`) let only the ground station publish teleop and only
the LiDAR bridge publish clouds. Through the real app and the mocked PX4."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from companion.security.certs import issue, make_ca, make_certificates
from companion.sim.processes import free_tcp_port
from companion.teleop.message import TeleopMessage
from companion.teleop.zenoh_link import TeleopPublisher

from .harness import wait_until

ZENOH_DIR = Path(__file__).resolve().parent.parent / "config" / "zenoh"
KEY = "companion/teleop/ground"


@pytest.fixture
def pki(tmp_path):
    """The product's certificates, a CA-signed stranger (CN "rogue") and one from another CA,
    and the shipped JSON5 files pointed at them."""
    tls = tmp_path / "tls"
    make_certificates(tls, ["localhost", "127.0.0.1"])
    ca_cert, ca_key = make_ca(tmp_path / "ca-unused")  # throwaway, to sign the rogue below
    del ca_cert, ca_key
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    ours = x509.load_pem_x509_certificate((tls / "ca.pem").read_bytes())
    our_key = serialization.load_pem_private_key((tls / "ca.key").read_bytes(), None)
    issue(tls, "rogue", [], ours, our_key)  # signed by our CA, but not a named party
    other = tmp_path / "other-ca"
    other_cert, other_key = make_ca(other, "some-other-ca")
    issue(other, "ground-station", [], other_cert, other_key)  # the right name, wrong CA
    files = {}
    for f in ZENOH_DIR.glob("*.json5"):
        out = tmp_path / f.name
        out.write_text(f.read_text().replace("/etc/companion/tls", str(tls)))
        files[f.stem] = out
    ground = files["ground-teleop"].read_text()
    files["rogue"] = tmp_path / "rogue.json5"
    files["rogue"].write_text(ground.replace("ground-station.", "rogue."))
    files["other-ca"] = tmp_path / "other-ca.json5"
    files["other-ca"].write_text(
        ground.replace(str(tls) + "/ground-station", str(other / "ground-station"))
    )
    return files


def _publish_for(publisher: TeleopPublisher, seconds: float, velocity=(1.0, 0.0, 0.0)) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        publisher.put(TeleopMessage(velocity, 0.0, "ned"))
        time.sleep(0.05)


def test_only_the_ground_station_flies_it(mock_px4, start_app, pki) -> None:
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    connect = [endpoint.replace("127.0.0.1", "localhost")]  # the name in vehicle.pem
    app = start_app(
        {
            "teleop": {
                "source": "zenoh",
                "zenoh": {
                    "listen": [endpoint],
                    "key": KEY,
                    "config_file": str(pki["vehicle-teleop"]),
                },
            }
        }
    )
    wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
    strangers = [
        TeleopPublisher("peer", [], connect, KEY, str(pki["rogue"])),  # CA-signed, not named
        TeleopPublisher("peer", [], connect, KEY, str(pki["other-ca"])),  # named, other CA
        TeleopPublisher("peer", [], connect, KEY),  # no TLS at all (tcp is not even offered)
    ]
    try:
        time.sleep(1.5)
        for stranger in strangers:
            _publish_for(stranger, 1.0)
        status = app.status()
        assert status["teleop_received"] == 0
        assert np.linalg.norm(mock_px4.status()["velocity_ned"][:2]) < 0.15
        # The ground station on another key under the namespace: ignored and counted.
        ground = TeleopPublisher(
            "peer", [], connect, "companion/teleop/other", str(pki["ground-teleop"])
        )
        time.sleep(1.5)
        _publish_for(ground, 1.0)
        status = app.status()
        assert status["teleop_foreign"] > 0
        assert status["teleop_received"] == 0
        ground.close()
        # ... and on its own key: obeyed.
        ground = TeleopPublisher("peer", [], connect, KEY, str(pki["ground-teleop"]))
        time.sleep(1.5)
        _publish_for(ground, 3.0)
        assert app.status()["teleop_received"] > 20
        assert mock_px4.status()["velocity_ned"][0] > 0.5
        assert "event=teleop_foreign key=companion/teleop/other" in app.log()
        ground.close()
    finally:
        for stranger in strangers:
            stranger.close()


# The bridge's key (zenoh-bridge-ros2dds), and rmw_zenoh's for /ouster/points in domain 3
# (any type hash: a Jazzy-style one here).
CLOUD_KEYS = {
    "bridge": ({}, "ouster/points"),
    "rmw_zenoh": (
        {"key": None, "ros2_topic": "/ouster/points", "ros2_domain": 3},
        "3/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_5ad4c1e0",
    ),
}


@pytest.mark.parametrize("style", sorted(CLOUD_KEYS))
def test_only_the_lidar_bridge_can_inject_clouds(tmp_path, mock_px4, start_app, pki, style) -> None:
    from companion.sim.processes import SimLidarProcess

    keys, cloud_key = CLOUD_KEYS[style]
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    connect = endpoint.replace("127.0.0.1", "localhost")
    app = start_app(
        {
            "perception": {
                "enabled": True,
                "listen": [endpoint],
                "zenoh_config_file": str(pki["vehicle-perception"]),
                **keys,
            }
        }
    )
    wall = {"objects": [{"type": "box", "center": [3.0, 0.0, -1.0], "size": [0.4, 6.0, 2.0]}]}
    rogue = SimLidarProcess(
        tmp_path / "rogue-lidar",
        wall,
        mock_px4.control_port,
        connect,
        str(pki["rogue"]),
        cloud_key,
    )
    try:
        # perception up first (on a busy machine the app takes seconds to start it)
        wait_until(lambda: app.status()["clouds"] is not None, 60, "perception to start")
        time.sleep(6.0)
        assert app.status()["clouds"] == 0  # a CA-signed stranger's clouds never arrive
    finally:
        rogue.stop()
    bridge = SimLidarProcess(
        tmp_path / "bridge-lidar",
        wall,
        mock_px4.control_port,
        connect,
        str(pki["lidar-bridge"]),
        cloud_key,
    )
    try:
        wait_until(lambda: app.status()["clouds"] > 5, 30, "clouds from the LiDAR bridge")
    finally:
        bridge.stop()
