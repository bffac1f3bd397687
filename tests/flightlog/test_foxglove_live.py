"""The live Foxglove server (flightlog/foxglove_live.py) against a WebSocket client that
subscribes and decodes, as Foxglove's app does; and that it is a window, never a way in."""

from __future__ import annotations

import base64
import json
import time
from pathlib import Path

import numpy as np
import pytest

from companion.bench.foxglove_client import FoxgloveSubscriber
from companion.core.frames import rotation_from_euler_frd
from companion.flightlog.foxglove_live import LiveServer
from companion.flightlog.foxglove_scene import FoxgloveScene
from companion.flightlog.log import FlightLog, read_log

descriptor_pb2 = pytest.importorskip("google.protobuf.descriptor_pb2")
from google.protobuf import descriptor_pool, message_factory  # noqa: E402

R = rotation_from_euler_frd(0.05, 0.1, -0.4)


def _control(t: float) -> dict:
    return {
        "t_s": t,
        "position_ned_m": [t, -1.0, -1.5],
        "R_body_to_ned": R.ravel().tolist(),
        "h1": 0.2,
        "virtual_obstacle_ned_m": [t + 2.0, -1.0, -1.5],
    }


def _protobuf_class(advertisement: dict):
    """The message class from the schema the server advertised (a FileDescriptorSet)."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(advertisement["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(advertisement["schemaName"]))


@pytest.fixture
def served(tmp_path):
    live = LiveServer("127.0.0.1", 0)
    log = FlightLog(tmp_path, scene=FoxgloveScene(0.5), live=live)
    client = None
    try:
        client = FoxgloveSubscriber(f"ws://127.0.0.1:{live.port}")
        deadline = time.monotonic() + 10
        while len(client.received.channels) < 11 and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)  # the subscriptions reach the server
        yield log, client, live
    finally:
        if client is not None:
            client.close()
        log.close()


def test_a_subscriber_receives_and_decodes_what_the_log_writes(served):
    log, client, _ = served
    info = client.received.server_info
    assert info["capabilities"] == []
    topics = {c["topic"]: c for c in client.received.channels.values()}
    assert {"/control", "/obstacles", "/cloud", "/events", "/tf", "/filter/scene"} <= set(topics)
    for i in range(100):
        log.put("/control", 10.0 + i * 0.01, _control(10.0 + i * 0.01))
    controls = client.wait_for("/control", 100)
    stamp_ns, payload = controls[0]
    assert stamp_ns == 10_000_000_000
    assert json.loads(payload)["position_ned_m"] == [10.0, -1.0, -1.5]
    (_, tf_payload), *_ = client.wait_for("/tf", 100)
    FrameTransforms = _protobuf_class(topics["/tf"])
    body = FrameTransforms.FromString(tf_payload).transforms[1]
    assert body.child_frame_id == "base_link_frd"
    assert (body.translation.x, body.translation.y) == pytest.approx((10.0, -1.0))
    (_, scene_payload), *_ = client.wait_for("/filter/scene", 1)
    scene = _protobuf_class(topics["/filter/scene"]).FromString(scene_payload)
    virtual = next(e for e in scene.entities if e.id == "virtual_obstacle")
    assert virtual.spheres[0].pose.position.x == pytest.approx(12.0)
    log.close()
    assert len(read_log(log.path)["/control"]) == 100  # the file got it all too


def test_the_server_is_no_way_to_command_anything(served):
    """A client that tries to publish, set parameters or call a service is refused by the
    server (status errors), and nothing it sent reaches the log."""
    log, client, _ = served
    client.send({"op": "advertise", "channels": [
        {"id": 1, "topic": "/control", "encoding": "json", "schemaName": "companion.Control"}
    ]})  # fmt: skip
    client.send(bytes([1, 1, 0, 0, 0]) + json.dumps(_control(99.0)).encode())
    client.send({"op": "setParameters", "parameters": [{"name": "cbf.eps_m", "value": 0.01}]})
    client.send({"op": "callService", "serviceId": 1, "callId": 1, "encoding": "json",
                 "payload": ""})  # fmt: skip
    deadline = time.monotonic() + 5
    while len(client.received.statuses) < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    statuses = [s["message"] for s in client.received.statuses]
    assert any("clientPublish" in s for s in statuses), statuses
    assert any("parameters" in s for s in statuses), statuses
    assert all(s["level"] == 2 for s in client.received.statuses)
    log.put("/control", 1.0, _control(1.0))
    log.close()
    controls = read_log(log.path)["/control"]
    assert [c["t_s"] for c in controls] == [1.0]


def test_it_listens_on_the_loopback_only_unless_told(tmp_path):
    live = LiveServer("127.0.0.1", 0)
    try:
        listening = _listening_addresses(live.port)
        assert listening == {"127.0.0.1"}, listening
    finally:
        live.close()


def test_a_live_view_without_a_file(tmp_path):
    live = LiveServer("127.0.0.1", 0)
    log = FlightLog(None, scene=FoxgloveScene(0.5), live=live)
    client = FoxgloveSubscriber(f"ws://127.0.0.1:{live.port}", topics={"/tf"})
    try:
        time.sleep(0.5)
        for i in range(10):
            log.put("/control", float(i), _control(float(i)))
        assert len(client.wait_for("/tf", 10)) == 10
        assert log.path is None
        assert list(tmp_path.iterdir()) == []
    finally:
        client.close()
        log.close()


def _listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses with a TCP socket listening on ``port`` (/proc/net/tcp)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, _, state = line.split()[1:4]
        address, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:
            found.add(".".join(str(b) for b in reversed(bytes.fromhex(address))))
    for line in Path("/proc/net/tcp6").read_text().splitlines()[1:]:
        local, _, state = line.split()[1:4]
        if state == "0A" and int(local.split(":")[1], 16) == port:
            found.add("ipv6:" + local.split(":")[0])
    return found


def test_weights_decode_as_floats(served):
    log, client, _ = served
    log.put("/obstacles", 1.0, {"t_s": 1.0, "points_ned_m": [[1.0, 2.0, 3.0]],
                                "weights": [1.0], "rows": [4]})  # fmt: skip
    ((_, payload),) = client.wait_for("/filter/obstacles", 1)
    topics = {c["topic"]: c for c in client.received.channels.values()}
    cloud = _protobuf_class(topics["/filter/obstacles"]).FromString(payload)
    values = np.frombuffer(cloud.data, dtype=np.float32)
    np.testing.assert_allclose(values, [1.0, 2.0, 3.0, 1.0, 4.0])
