"""Foxglove's own messages in the flight log (flightlog/foxglove_scene.py), decoded as Foxglove
would.

Every protobuf message is decoded with the schema the file itself carries (mcap-protobuf-
support builds the classes from it), and that schema is checked to be foxglove-sdk's. What is
decoded is then checked against the records it came from: the vehicle where the odometry put
it, the body frame turned as R says, the eps sphere eps wide, the weights summing to 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from foxglove import messages as fm

from companion.core.frames import rotation_from_euler_frd
from companion.flightlog.foxglove_scene import TOPICS, FoxgloveScene
from companion.flightlog.log import FlightLog, read_log

mcap_protobuf = pytest.importorskip("mcap_protobuf.decoder")
from mcap.reader import make_reader  # noqa: E402

EPS = 0.5
R = rotation_from_euler_frd(0.1, -0.2, 1.0)


def _control(t: float, position, virtual=None, h1=0.3) -> dict:
    return {
        "t_s": t,
        "position_ned_m": list(position),
        "R_body_to_ned": R.ravel().tolist(),
        "h1": h1,
        "virtual_obstacle_ned_m": virtual,
    }


def _write_flight(tmp_path, scene=True) -> FlightLog:
    log = FlightLog(tmp_path, scene=FoxgloveScene(EPS) if scene else None)
    for i in range(300):  # 3 s at 100 Hz, flying north at 1 m/s
        t = i * 0.01
        log.put("/control", t, _control(t, (t, 0.5, -1.2), virtual=[t + 1.0, 1.0, -1.7]))
    log.put("/obstacles", 1.0, {
        "t_s": 1.0, "points_ned_m": [[2.0, 0.0, -1.0], [2.0, 0.2, -1.0], [0.0, 0.0, 0.3]],
        "weights": [0.75, 0.25, 1.0], "rows": [0, 0, 2],
    })  # fmt: skip
    log.put("/cloud", 1.5, {"t_s": 1.5, "scan_stamp_s": 1.4, "points_ned_m": [[3.0, 1.0, -1.0]]})
    log.event(2.0, "fault", kind="odometry_stale")
    log.event(2.1, "state", old="flying", new="holding")
    log.close()
    return log


def _decoded(path) -> dict[str, list]:
    """Foxglove's topics, each message decoded with the schema in the file."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[mcap_protobuf.DecoderFactory()])
        for schema, channel, _, proto in reader.iter_decoded_messages(topics=list(TOPICS)):
            assert channel.message_encoding == "protobuf"
            out.setdefault(channel.topic, []).append((schema, None, proto))
    return out


def test_the_schemas_are_foxglove_sdks_and_every_topic_is_written(tmp_path):
    decoded = _decoded(_write_flight(tmp_path).path)
    assert set(decoded) == set(TOPICS)
    for topic, entries in decoded.items():
        schema = entries[0][0]
        expected = TOPICS[topic].get_schema()
        assert (schema.name, schema.encoding) == (expected.name, "protobuf")
        assert schema.data == expected.data, topic


def test_frames_put_the_vehicle_where_odometry_says_turned_as_R_says(tmp_path):
    decoded = _decoded(_write_flight(tmp_path).path)
    tfs = decoded["/tf"]
    assert len(tfs) == 300
    _, _, last = tfs[-1]
    world, body = last.transforms
    assert (world.parent_frame_id, world.child_frame_id) == ("map", "world_ned")
    assert (body.parent_frame_id, body.child_frame_id) == ("world_ned", "base_link_frd")
    t = body.translation
    assert (t.x, t.y, t.z) == pytest.approx((2.99, 0.5, -1.2))
    q = body.rotation
    np.testing.assert_allclose(_rotation(q.w, q.x, q.y, q.z), R, atol=1e-9)
    # map is ENU: NED's north is map's y, down is map's -z.
    q = world.rotation
    enu_from_ned = _rotation(q.w, q.x, q.y, q.z)
    np.testing.assert_allclose(enu_from_ned @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(enu_from_ned @ [0, 0, 1], [0, 0, -1], atol=1e-12)
    stamp = last.transforms[1].timestamp
    assert stamp.seconds + stamp.nanos * 1e-9 == pytest.approx(2.99)


def test_the_scene_draws_eps_round_the_vehicle_and_the_virtual_obstacle(tmp_path):
    decoded = _decoded(_write_flight(tmp_path).path)
    scenes = decoded["/filter/scene"]
    assert 50 <= len(scenes) <= 70  # 20 Hz over 3 s
    _, _, update = scenes[-1]
    entities = {e.id: e for e in update.entities}
    eps = entities["eps"]
    assert eps.frame_id == "base_link_frd"
    assert eps.frame_locked
    assert eps.spheres[0].size.x == pytest.approx(2 * EPS)
    virtual = entities["virtual_obstacle"]
    assert virtual.frame_id == "world_ned"
    p = virtual.spheres[0].pose.position
    t = float(virtual.timestamp.seconds + virtual.timestamp.nanos * 1e-9)
    assert (p.x, p.y, p.z) == pytest.approx((t + 1.0, 1.0, -1.7))
    arrow = virtual.arrows[0]
    q = arrow.pose.orientation
    offset = np.array([1.0, 0.5, -0.5])
    along = _rotation(q.w, q.x, q.y, q.z) @ [1, 0, 0]
    np.testing.assert_allclose(along, offset / np.linalg.norm(offset), atol=1e-9)
    assert arrow.shaft_length + arrow.head_length == pytest.approx(np.linalg.norm(offset))
    path = decoded["/vehicle/path"][-1][2].entities[0].lines[0]
    assert len(path.points) == pytest.approx(2.0 / 0.05, abs=3)  # 2 m at 0.05 m


def test_obstacles_carry_their_weights_and_rows(tmp_path):
    decoded = _decoded(_write_flight(tmp_path).path)
    ((_, _, cloud),) = decoded["/filter/obstacles"]
    assert cloud.frame_id == "world_ned"
    names = [f.name for f in cloud.fields]
    assert names == ["x", "y", "z", "weight", "sector"]
    points = np.frombuffer(cloud.data, dtype=np.float32).reshape(-1, cloud.point_stride // 4)
    np.testing.assert_allclose(points[:, :3], [[2, 0, -1], [2, 0.2, -1], [0, 0, 0.3]], atol=1e-6)
    np.testing.assert_allclose(points[:, 3], [0.75, 0.25, 1.0])
    np.testing.assert_allclose(points[:, 4], [0, 0, 2])
    ((_, _, scan),) = decoded["/lidar/points"]
    assert len(scan.data) == scan.point_stride == 12


def test_events_reach_the_log_panel_faults_as_warnings(tmp_path):
    decoded = _decoded(_write_flight(tmp_path).path)
    logs = [entry[2] for entry in decoded["/log"]]
    assert [entry.message for entry in logs] == [
        "fault kind=odometry_stale",
        "state old=flying new=holding",
    ]
    assert logs[0].level == int(fm.LogLevel.Warning.value)
    assert logs[1].level == int(fm.LogLevel.Info.value)


def test_the_json_topics_still_read_beside_them_and_old_logs_too(tmp_path):
    new = read_log(_write_flight(tmp_path / "new").path)
    old = read_log(_write_flight(tmp_path / "old", scene=False).path)
    assert set(new) == set(old) == {"/control", "/obstacles", "/cloud", "/events"}
    assert len(new["/control"]) == len(old["/control"]) == 300
    assert new["/obstacles"][0]["weights"] == [0.75, 0.25, 1.0]


def test_a_record_the_scene_cannot_draw_costs_only_its_drawing(tmp_path):
    log = FlightLog(tmp_path, scene=FoxgloveScene(EPS))
    log.put("/control", 0.0, _control(0.0, (0.0, 0.0, -1.0)))
    log.put("/obstacles", 0.1, {"t_s": 0.1, "points_ned_m": "not points"})  # a bug's record
    log.put("/control", 0.2, _control(0.2, (0.1, 0.0, -1.0)) | {"position_ned_m": [math.nan] * 3})
    log.put("/control", 0.3, _control(0.3, (0.2, 0.0, -1.0)))
    log.close()
    assert len(read_log(log.path)["/control"]) == 3
    assert len(_decoded(log.path)["/tf"]) == 2  # the NaN pose is not drawn
    assert log.problem is None


def _rotation(w, x, y, z) -> np.ndarray:
    from companion.core.frames import rotation_from_quaternion

    return rotation_from_quaternion(w, x, y, z)
