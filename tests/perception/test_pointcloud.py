"""PointCloud2 CDR decoding: layouts read from the message, filtering, and refusals."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from companion.perception.pointcloud import (
    BlindCloudError,
    CloudDecodeError,
    CloudFilter,
    decode_pointcloud2,
    encode_pointcloud2,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
PF = TS.types["sensor_msgs/msg/PointField"]
NO_FILTER = CloudFilter(
    min_range_m=0.0, max_range_m=1e9, self_box_min_m=(0, 0, 0), self_box_max_m=(0, 0, 0)
)


def cloud_bytes(records: np.ndarray, fields, height=1, row_pad=0, **overrides) -> bytes:
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    point_step = records.dtype.itemsize
    width = records.size // height
    rows = records.tobytes()
    if row_pad:
        rows = b"".join(
            rows[r * width * point_step : (r + 1) * width * point_step] + bytes(row_pad)
            for r in range(height)
        )
    msg = dict(
        header=Header(stamp=Time(sec=3, nanosec=500_000_000), frame_id="os_sensor"),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=False,
        point_step=point_step,
        row_step=width * point_step + row_pad,
        data=np.frombuffer(rows, dtype=np.uint8),
        is_dense=False,
    )
    msg.update(overrides)
    return bytes(
        TS.serialize_cdr(
            TS.types["sensor_msgs/msg/PointCloud2"](**msg), "sensor_msgs/msg/PointCloud2"
        )
    )


def test_round_trip_of_the_simulated_lidar_format():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-10, 10, size=(64 * 16, 3))
    decoded = decode_pointcloud2(encode_pointcloud2(pts, 12.25, "os_sensor", 64), NO_FILTER)
    np.testing.assert_allclose(decoded.points_sensor, pts.astype(np.float32), rtol=0, atol=0)
    assert (decoded.height, decoded.width, decoded.stamp_s) == (64, 16, 12.25)


def test_ouster_layout_with_intensity_first_and_float64_z_and_row_padding():
    dtype = np.dtype(
        {
            "names": ["intensity", "x", "y", "z", "ring"],
            "formats": ["<f4", "<f4", "<f4", "<f8", "<u2"],
            "offsets": [0, 4, 8, 16, 24],
            "itemsize": 32,
        }
    )
    rec = np.zeros(6, dtype=dtype)
    rec["x"], rec["y"], rec["z"] = [1, 2, 3, 4, 5, 6], [0.5] * 6, [-1.0] * 6
    fields = [
        PF(name="intensity", offset=0, datatype=7, count=1),
        PF(name="x", offset=4, datatype=7, count=1),
        PF(name="y", offset=8, datatype=7, count=1),
        PF(name="z", offset=16, datatype=8, count=1),
        PF(name="ring", offset=24, datatype=4, count=1),
    ]
    decoded = decode_pointcloud2(cloud_bytes(rec, fields, height=2, row_pad=8), NO_FILTER)
    np.testing.assert_allclose(decoded.points_sensor[:, 0], [1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(decoded.points_sensor[:, 2], -1.0)


def test_invalid_returns_range_and_self_box_are_dropped_and_counted():
    pts = np.array(
        [
            [0, 0, 0],
            [np.nan, 1, 1],
            [np.inf, 0, 0],  # invalid
            [0.1, 0.1, 0.0],  # inside the self box (and < min range)
            [0.2, 0.0, 0.05],  # inside the self box, beyond min range 0.15
            [100.0, 0, 0],  # beyond max range
            [5.0, 0, 0],
            [0, -7.0, 1.0],  # kept
        ]
    )
    f = CloudFilter(min_range_m=0.15, max_range_m=50.0)
    decoded = decode_pointcloud2(encode_pointcloud2(pts, 1.0, "s"), f)
    np.testing.assert_allclose(decoded.points_sensor, [[5, 0, 0], [0, -7, 1]])
    assert decoded.dropped_invalid == 3
    assert decoded.dropped_range == 2
    assert decoded.dropped_self == 1


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda f: [x for x in f if x.name != "z"], "no 'z' field"),
        (lambda f: [PF(name="x", offset=0, datatype=3, count=1), *f[1:]], "datatype"),
        (lambda f: [PF(name="x", offset=14, datatype=7, count=1), *f[1:]], "outside"),
    ],
)
def test_wrong_fields_are_refused(mutate, match):
    rec = np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("p", "<f4")])
    fields = [PF(name=a, offset=4 * i, datatype=7, count=1) for i, a in enumerate("xyz")]
    with pytest.raises(CloudDecodeError, match=match):
        decode_pointcloud2(cloud_bytes(rec, mutate(fields)), NO_FILTER)


N_BLIND = 64 * 16


@pytest.mark.parametrize(
    "points",
    [
        np.full((N_BLIND, 3), np.nan),
        np.full((N_BLIND, 3), np.inf),
        np.zeros((N_BLIND, 3)),  # all at the origin: what an Ouster sends for no return
        np.tile([0.2, 0.0, 0.05], (N_BLIND, 1)),  # all inside the airframe's box
        np.tile([80.0, 0.0, 0.0], (N_BLIND, 1)),  # all beyond the maximum range
        np.empty((0, 3)),  # width 0
    ],
    ids=["nan", "inf", "origin", "airframe", "beyond_range", "empty"],
)
def test_a_well_formed_cloud_with_no_usable_return_is_a_blind_sensor(points):
    """Issue 13, item 1: such a cloud kept perception fresh, and the vehicle flew on."""
    height = 64 if len(points) else 1
    with pytest.raises(BlindCloudError, match="blind: 0 of"):
        decode_pointcloud2(encode_pointcloud2(points, 1.0, "s", height), CloudFilter())


def test_below_the_usable_share_a_cloud_is_blind_and_at_it_a_view():
    points = np.zeros((1000, 3))
    points[:10] = [3.0, 0.0, 0.0]  # 1% of the points: a view
    decoded = decode_pointcloud2(encode_pointcloud2(points, 1.0, "s"), CloudFilter())
    assert decoded.points_sensor.shape == (10, 3)
    points[9] = 0.0  # 0.9%: blind
    with pytest.raises(BlindCloudError, match="9 of 1000"):
        decode_pointcloud2(encode_pointcloud2(points, 1.0, "s"), CloudFilter())


def test_a_field_named_twice_is_refused():
    """A second ``x`` (at the padding) was taken, so every x was 0 (issue 13, item 1)."""
    rec = np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("p", "<f4")])
    rec["x"] = 2.0
    fields = [PF(name=a, offset=4 * i, datatype=7, count=1) for i, a in enumerate("xyz")]
    fields.append(PF(name="x", offset=12, datatype=7, count=1))
    with pytest.raises(CloudDecodeError, match=r"\['x'\] appear more than once"):
        decode_pointcloud2(cloud_bytes(rec, fields), NO_FILTER)


def test_inconsistent_sizes_are_refused():
    rec = np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("p", "<f4")])
    fields = [PF(name=a, offset=4 * i, datatype=7, count=1) for i, a in enumerate("xyz")]
    with pytest.raises(CloudDecodeError, match="row_step"):
        decode_pointcloud2(cloud_bytes(rec, fields, row_step=8), NO_FILTER)
    with pytest.raises(CloudDecodeError, match="bytes"):
        decode_pointcloud2(cloud_bytes(rec, fields, width=5, row_step=80), NO_FILTER)
    with pytest.raises(CloudDecodeError, match="absurd"):
        decode_pointcloud2(cloud_bytes(rec, fields, height=100_000, width=100_000), NO_FILTER)
    with pytest.raises(CloudDecodeError, match="big-endian"):
        decode_pointcloud2(cloud_bytes(rec, fields, is_bigendian=True), NO_FILTER)


VALID = encode_pointcloud2(np.random.default_rng(1).uniform(-5, 5, (32, 3)), 2.0, "s", 4)


@settings(max_examples=400, deadline=None)
@given(
    cut=st.integers(0, len(VALID)),
    flips=st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(0, 255)), max_size=8),
)
def test_fuzzed_payloads_only_ever_raise_cloud_decode_error(cut, flips):
    data = bytearray(VALID[:cut])
    for index, value in flips:
        if index < len(data):
            data[index] = value
    try:
        decoded = decode_pointcloud2(bytes(data), CloudFilter())
    except CloudDecodeError:
        return
    assert np.isfinite(decoded.points_sensor).all()


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=2000))
def test_random_bytes_are_refused_cleanly(data):
    with contextlib.suppress(CloudDecodeError):
        decode_pointcloud2(data, CloudFilter())
