"""The project's fuzz suite (issue 13): every decoder and parser that takes outside bytes,
fed what hypothesis makes of them. The property each time: no exception but the decoder's
own error type, and afterwards a state the design documents as safe.

  PointCloud2 CDR (layouts, sizes, values, stamps)  -> CloudDecodeError, or finite points
                                                       inside the filter's range; through
                                                       the perception worker, never a raise
  teleop messages (bytes, JSON of any shape)        -> TeleopDecodeError, or a bounded command
  the operator channel (datagrams)                  -> always an answer; a command only when
                                                       finite; engage only when asked
  configuration files (YAML text, documents)        -> ConfigError, or valid settings
  MAVLink odometry as the PX4 edge takes it         -> an Odometry; the tracker never raises
                                                       and flies only on finite states
"""

from __future__ import annotations

import contextlib
import json
import math
from types import SimpleNamespace

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from companion.app.odometry_timing import OdometryTracker
from companion.config import ConfigError, load_settings, parse_settings
from companion.core.obstacles import ObstacleSet
from companion.edges.operator import OperatorChannel
from companion.edges.px4_messages import (
    odometry_from_mavlink_json,
    odometry_from_mavsdk,
    px4_thrust_from_json,
)
from companion.perception.pointcloud import CloudDecodeError, CloudFilter, decode_pointcloud2
from companion.perception.transform import Extrinsics, PoseHistory
from companion.perception.voxel_map import MapConfig
from companion.perception.worker import PerceptionWorker
from companion.teleop.message import TeleopDecodeError, decode_teleop

TS = get_typestore(Stores.ROS2_HUMBLE)
PF = TS.types["sensor_msgs/msg/PointField"]
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

floats_any = st.floats(allow_nan=True, allow_infinity=True, width=32)


@st.composite
def pointclouds(draw) -> bytes:
    """PointCloud2 messages whose layout, sizes, values and stamp are all drawn."""
    height = draw(st.integers(0, 6))
    width = draw(st.integers(0, 40))
    names = draw(st.lists(st.sampled_from(["x", "y", "z", "intensity", "ring", "t"]), max_size=7))
    fields = [
        PF(
            name=name,
            offset=draw(st.integers(0, 40)),
            datatype=draw(st.integers(0, 9)),
            count=draw(st.integers(0, 2)),
        )
        for name in names
    ]
    point_step = draw(st.integers(0, 48))
    row_step = draw(st.one_of(st.just(point_step * width), st.integers(0, 2000)))
    values = draw(st.lists(floats_any, max_size=height * max(width, 1) * 4 + 4))
    data = np.array(values, dtype=np.float32).tobytes()
    if draw(st.booleans()):  # mostly the size it claims, sometimes not
        data = (data * (1 + row_step * height // max(len(data), 1)))[: row_step * height]
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    msg = TS.types["sensor_msgs/msg/PointCloud2"](
        header=Header(
            stamp=Time(
                sec=draw(st.integers(-(2**31), 2**31 - 1)), nanosec=draw(st.integers(0, 2**32 - 1))
            ),
            frame_id=draw(st.text(max_size=8)),
        ),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=draw(st.booleans()),
        point_step=point_step,
        row_step=row_step,
        data=np.frombuffer(data, dtype=np.uint8),
        is_dense=draw(st.booleans()),
    )
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))


@FUZZ
@given(pointclouds())
def test_pointcloud2_of_any_layout_decodes_to_finite_points_in_range_or_is_refused(payload):
    f = CloudFilter()
    try:
        cloud = decode_pointcloud2(payload, f)
    except CloudDecodeError:
        return
    pts = cloud.points_sensor
    assert pts.ndim == 2
    assert pts.shape[1] == 3
    assert np.isfinite(pts).all()
    r = np.linalg.norm(pts, axis=1)
    assert (r >= f.min_range_m - 1e-4).all()
    assert (r <= f.max_range_m + 1e-3).all()
    assert math.isfinite(cloud.stamp_s)


def _worker(published: list) -> PerceptionWorker:
    worker = PerceptionWorker(
        None, "k", PoseHistory(), published.append, lambda: np.zeros(3),
        Extrinsics.identity(), CloudFilter(), MapConfig(), 50,
    )  # fmt: skip
    worker.add_pose(-1e10, np.zeros(3), np.eye(3))
    worker.add_pose(1e10, np.zeros(3), np.eye(3))
    return worker


@FUZZ
@given(st.lists(st.one_of(pointclouds(), st.binary(max_size=300)), min_size=1, max_size=4))
def test_the_perception_worker_never_raises_and_counts_every_cloud(payloads):
    published: list[ObstacleSet] = []
    worker = _worker(published)
    for payload in payloads:
        worker.process(payload)
    s = worker.stats
    assert s.clouds + s.rejected == len(payloads)  # each one mapped or refused with a reason
    assert s.clouds == len(published)
    for obstacles in published:
        assert np.isfinite(obstacles.points_ned).all()


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | floats_any.map(float) | st.text(max_size=6),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
teleop_like = st.fixed_dictionaries(
    {},
    optional={
        "seq": json_values,
        "frame": st.sampled_from(["ned", "heading", "body", 3]),
        "velocity_m_s": st.lists(json_values | floats_any.map(float), max_size=4),
        "yaw_rate_rad_s": json_values | floats_any.map(float),
        "enable": json_values,
    },
)


def _dumps(value) -> bytes:
    return json.dumps(value, allow_nan=True).encode()


@FUZZ
@given(st.one_of(st.binary(max_size=1100), json_values.map(_dumps), teleop_like.map(_dumps)))
@example(b"[" * 1000)  # RecursionError escaped (issue 13, item 3)
def test_teleop_of_any_bytes_is_a_bounded_command_or_refused(payload):
    try:
        m = decode_teleop(payload)
    except TeleopDecodeError:
        return
    assert all(math.isfinite(v) and abs(v) <= 20.0 for v in m.velocity_m_s)
    assert math.isfinite(m.yaw_rate_rad_s)
    assert abs(m.yaw_rate_rad_s) <= 5.0
    assert m.frame in ("ned", "heading")
    assert isinstance(m.enable, bool)


class _Transport:
    def __init__(self) -> None:
        self.sent: list[dict] = []

    def sendto(self, data: bytes, addr) -> None:
        self.sent.append(json.loads(data))


operator_like = st.fixed_dictionaries(
    {"cmd": st.sampled_from(["velocity", "engage", "status", "loop_stats", "inject_stall", "x"])},
    optional={
        "ned": json_values | st.lists(floats_any.map(float), max_size=4),
        "yaw_rate": json_values | floats_any.map(float),
        "reset": json_values,
        "seconds": json_values,
    },
)


@FUZZ
@given(
    st.lists(
        st.one_of(st.binary(max_size=300), json_values.map(_dumps), operator_like.map(_dumps)),
        min_size=1,
        max_size=6,
    ),
    st.booleans(),
)
@example([b"[" * 1000, b'{"cmd": "velocity", "ned": [1, 0, 0], "yaw_rate": 1e6}'], False)
@example([b'{"cmd": "velocity", "ned": [1, 0, 0]}', b'{"cmd": "engage"}'], True)
def test_the_operator_channel_always_answers_and_takes_only_finite_commands(datagrams, vehicle):
    channel = OperatorChannel(
        lambda: {"state": "flying"}, loop_stats=lambda reset: {"ticks": 1},
        allow_engage=not vehicle, allow_steer=not vehicle,
    )  # fmt: skip
    transport = _Transport()
    channel.connection_made(transport)
    for datagram in datagrams:
        channel.datagram_received(datagram, ("127.0.0.1", 9))
    assert len(transport.sent) == len(datagrams)  # every datagram answered
    assert all(isinstance(r.get("ok"), bool) for r in transport.sent)
    c = channel.command
    if c is not None:
        assert not vehicle  # a vehicle link never takes a velocity from here
        assert np.asarray(c.velocity_ned).shape == (3,)
        assert np.isfinite(c.velocity_ned).all()
        assert math.isfinite(c.yaw_rate_rad_s)
    if vehicle:
        assert not channel.engage_requested
    assert channel.stall_request_s == 0.0  # fault injection is off


config_like = st.dictionaries(
    st.sampled_from(["vehicle", "cbf", "filter", "controller", "loop", "px4", "perception",
                     "operator", "teleop", "flight_log", "obstacles", "bogus"]),
    st.dictionaries(
        st.sampled_from(["mass_kg", "eps_m", "p0", "K_v", "rate_hz", "engage", "key", "listen",
                         "connection_url", "simulation", "directory", "static_points_ned",
                         "bind_address", "port", "voxel_m", "sensor_rotation_body", "x"]),
        json_values,
        max_size=4,
    ),
    max_size=5,
)  # fmt: skip


@FUZZ
@given(config_like)
def test_any_configuration_document_is_valid_or_refused_with_config_error(document):
    with contextlib.suppress(ConfigError):
        parse_settings(document, "fuzz.yaml")


@FUZZ
@given(st.text(max_size=300))
def test_any_configuration_text_is_valid_or_refused_with_config_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "c.yaml"
    path.write_text(text)
    with contextlib.suppress(ConfigError):
        load_settings(path)


def _vec(draw, names):
    return SimpleNamespace(**{n: draw(floats_any) for n in names})


@st.composite
def mavsdk_odometry(draw):
    """What MAVSDK hands the PX4 edge for one ODOMETRY: any floats at all."""
    return SimpleNamespace(
        time_usec=draw(st.integers(0, 2**63 - 1)),
        position_body=_vec(draw, ("x_m", "y_m", "z_m")),
        velocity_body=_vec(draw, ("x_m_s", "y_m_s", "z_m_s")),
        q=_vec(draw, ("w", "x", "y", "z")),
        angular_velocity_body=_vec(draw, ("roll_rad_s", "pitch_rad_s", "yaw_rad_s")),
    )


@FUZZ
@given(
    st.lists(mavsdk_odometry(), min_size=1, max_size=30),
    st.lists(st.integers(0, 255) | st.none(), min_size=1, max_size=30),
)
def test_odometry_of_any_values_is_never_flown_on_unless_finite(samples, counters):
    tracker = OdometryTracker(0.3, 0.01, 2.58, 9.81)
    for k, sample in enumerate(samples):
        with np.errstate(all="ignore"):
            odo = odometry_from_mavsdk(sample, 0.01 * k, counters[k % len(counters)])
        state = tracker.update(0.01 * k, odo, 25.3)
        if state.usable:
            assert np.isfinite(state.position_ned).all()
            assert np.isfinite(state.velocity_ned).all()
            assert np.isfinite(state.R_body_to_ned).all()


@FUZZ
@given(st.text(max_size=80) | json_values.map(lambda v: json.dumps(v)))
def test_px4_thrust_of_any_json_is_a_throttle_or_nothing(fields_json):
    got = px4_thrust_from_json(fields_json, 1.0)
    assert got is None or 0.0 <= got[1] <= 1.0


ODOMETRY_JSON = (
    '{"message_id":331,"message_name":"ODOMETRY","child_frame_id":12,"estimator_type":3,'
    '"frame_id":1,"pitchspeed":0.5,"pose_covariance":[null],"q":[1.0,0.0,0.0,0.0],'
    '"quality":100,"reset_counter":7,"rollspeed":0.25,"time_usec":3999953,'
    '"velocity_covariance":[null],"vx":1.0,"vy":-2.0,"vz":0.5,"x":3.0,"y":4.0,"yawspeed":0.0,'
    '"z":-1.3}'
)  # what MAVSDK's mavlink_direct handed over from the mock (PX4's field names)


def test_odometry_as_mavlink_direct_hands_it_over():
    odo = odometry_from_mavlink_json(ODOMETRY_JSON, 2.0)
    assert odo.time_usec == 3999953
    assert odo.position_ned.tolist() == [3.0, 4.0, -1.3]
    assert odo.velocity_ned.tolist() == [1.0, -2.0, 0.5]
    assert odo.rates_frd_rad_s.tolist() == [0.25, 0.5, 0.0]
    assert odo.reset_counter == 7
    np.testing.assert_allclose(odo.R_body_to_ned, np.eye(3))
    nan = odometry_from_mavlink_json(ODOMETRY_JSON.replace('"x":3.0', '"x":null'), 2.0)
    assert not nan.finite()  # NaN comes as null: kept as NaN, which the tracker refuses
    assert odo.position_variance_ned_m2 is None  # the mock's old NaN covariance: unknown


def test_odometry_carries_the_ekfs_position_variance():
    # PX4 SITL's, as mavlink_direct handed it over (EKF2 on SIH, on the ground).
    pose = [0.0435, 0, 0, 0, 0, 0, 0.0436, 0, 0, 0, 0, 0.0047, 0, 0, 0, 4e-4, 0, 0, 4e-4, 0, 0.035]
    fields = ODOMETRY_JSON.replace('"pose_covariance":[null]', f'"pose_covariance":{pose}')
    odo = odometry_from_mavlink_json(fields, 2.0)
    np.testing.assert_allclose(odo.position_variance_ned_m2, [0.0435, 0.0436, 0.0047])
    for bad in ("[null, 0, 0]", str([-1.0] * 21), str([0.1] * 20), '"x"'):
        broken = ODOMETRY_JSON.replace('"pose_covariance":[null]', f'"pose_covariance":{bad}')
        odo = odometry_from_mavlink_json(broken, 2.0)
        assert odo is not None, bad
        assert odo.position_variance_ned_m2 is None, bad


@FUZZ
@given(json_values.map(json.dumps) | st.text(max_size=200))
@example(ODOMETRY_JSON.replace('"q":[1.0,0.0,0.0,0.0]', '"q":[1.0]'))
def test_odometry_json_of_any_shape_is_an_odometry_or_nothing(fields_json):
    odo = odometry_from_mavlink_json(fields_json, 1.0)
    assert odo is None or odo.position_ned.shape == (3,)
    variance = None if odo is None else odo.position_variance_ned_m2
    assert variance is None or (variance.shape == (3,) and np.all(variance >= 0.0))
