"""``sensor_msgs/PointCloud2`` in CDR (as ouster-ros publishes it and zenoh-bridge-ros2dds
carries it) to an (N, 3) array of valid returns in the sensor frame.

CDR is decoded by ``rosbags`` (a well-kept pure-Python ROS 2 serialiser), not by hand. The
point layout is then read from the message itself: the x/y/z field offsets and types, the
point step, the row step, organised (64 x 1024) or unorganised. Invalid returns (zero range,
NaN, inf), returns outside [min, max] range and returns inside the airframe's self-filter box
are dropped and counted. Anything malformed raises :class:`CloudDecodeError` with the reason.

A well-formed cloud with (nearly) no usable return is a blind sensor, not a view of empty
space: all NaN or inf, all at the origin, all inside the airframe's box, or no points at all.
Taken as seen, it kept perception fresh while the vehicle flew on the old map (issue 13,
item 1). It raises :class:`BlindCloudError`: counted, logged with the breakdown, and with no
new obstacle set perception goes stale and the vehicle brakes to a hover. An Ouster sees the
ground and the walls in every scan it takes near them; below ``min_usable_share`` of its
points it sees nothing the filter could trust.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rosbags.typesys import Stores, get_typestore

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
MAX_POINTS = 4_000_000  # an OS-128 at 2048 columns is 262,144; past this it is garbage
_TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
_DATATYPES = {7: np.float32, 8: np.float64}  # PointField.FLOAT32, FLOAT64


class CloudDecodeError(ValueError):
    """The payload is not a usable PointCloud2; the message says why."""


class BlindCloudError(CloudDecodeError):
    """A well-formed cloud with too few usable returns to be a view (module docstring)."""


@dataclass(frozen=True)
class CloudFilter:
    min_range_m: float = 0.3
    max_range_m: float = 50.0
    # Axis-aligned box in the sensor frame that contains the airframe: returns inside are the
    # vehicle itself (arms, props, legs).
    self_box_min_m: tuple[float, float, float] = (-0.35, -0.35, -0.3)
    self_box_max_m: tuple[float, float, float] = (0.35, 0.35, 0.1)
    # Fewer usable returns than this share of the cloud's points is a blind sensor.
    min_usable_share: float = 0.01


@dataclass(frozen=True)
class DecodedCloud:
    stamp_s: float
    frame_id: str
    points_sensor: np.ndarray  # (N, 3) float64, valid returns only
    height: int
    width: int
    organised_valid: np.ndarray | None  # (height, width) bool mask of kept returns
    ranges_m: np.ndarray | None  # (height, width) range image (inf where no return)
    points_image: np.ndarray | None  # (height, width, 3) raw sensor-frame returns (organised)
    dropped_invalid: int
    dropped_range: int
    dropped_self: int


def decode_pointcloud2(payload: bytes | memoryview, cloud_filter: CloudFilter) -> DecodedCloud:
    try:
        msg = _TYPESTORE.deserialize_cdr(bytes(payload), POINTCLOUD2)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, IndexError, ...
        raise CloudDecodeError(f"not a PointCloud2 in CDR: {type(exc).__name__}: {exc}") from None
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    n = height * width
    if n > MAX_POINTS:
        raise CloudDecodeError(f"absurd size {height} x {width}")
    if msg.is_bigendian:
        raise CloudDecodeError("big-endian clouds are not supported")
    names = [f.name for f in msg.fields]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:  # which one is meant? ouster-ros never repeats one
        raise CloudDecodeError(f"field(s) {repeated} appear more than once")
    fields = {f.name: f for f in msg.fields}
    for axis in "xyz":
        f = fields.get(axis)
        if f is None:
            raise CloudDecodeError(f"no '{axis}' field (fields: {sorted(fields)})")
        if f.datatype not in _DATATYPES or f.count != 1:
            raise CloudDecodeError(f"field '{axis}' has datatype {f.datatype}, count {f.count}")
        size = np.dtype(_DATATYPES[f.datatype]).itemsize
        if f.offset < 0 or f.offset + size > point_step:
            raise CloudDecodeError(
                f"field '{axis}' at offset {f.offset} outside point {point_step}"
            )
    if row_step < point_step * width:
        raise CloudDecodeError(f"row_step {row_step} < point_step {point_step} x width {width}")
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size != row_step * height:
        raise CloudDecodeError(f"data has {data.size} bytes, expected {row_step * height}")
    rows = data.reshape(height, row_step)[:, : point_step * width]
    dtype = np.dtype(
        {
            "names": ["x", "y", "z"],
            "formats": [_DATATYPES[fields[a].datatype] for a in "xyz"],
            "offsets": [fields[a].offset for a in "xyz"],
            "itemsize": point_step,
        }
    )
    structured = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    # Component by component: numpy is several times faster on long rows than on (N, 3).
    x = structured["x"].astype(np.float64)
    y = structured["y"].astype(np.float64)
    z = structured["z"].astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        rng = np.sqrt(x * x + y * y + z * z)  # NaN and inf in any component propagate
        valid = np.isfinite(rng) & (rng > 1e-6)
        in_range = valid & (rng >= cloud_filter.min_range_m) & (rng <= cloud_filter.max_range_m)
        (lx, ly, lz), (hx, hy, hz) = cloud_filter.self_box_min_m, cloud_filter.self_box_max_m
        inside_self = (x >= lx) & (x <= hx) & (y >= ly) & (y <= hy) & (z >= lz) & (z <= hz)
    keep = in_range & ~inside_self
    kept = int(np.count_nonzero(keep))
    if kept == 0 or kept < cloud_filter.min_usable_share * n:
        raise BlindCloudError(
            f"blind: {kept} of {n} returns usable ({n - int(np.count_nonzero(valid))} none, "
            f"NaN, inf or at the origin; {int(np.count_nonzero(valid & ~in_range))} out of "
            f"range; {int(np.count_nonzero(in_range & inside_self))} inside the airframe)"
        )
    xyz = np.stack((x, y, z), axis=-1) if height > 1 else None
    stamp = float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)
    ranges = np.where(valid, rng, np.inf) if height > 1 else None
    return DecodedCloud(
        stamp_s=stamp,
        frame_id=str(msg.header.frame_id),
        points_sensor=np.column_stack((x[keep], y[keep], z[keep])),
        height=height,
        width=width,
        organised_valid=keep if height > 1 else None,
        ranges_m=ranges,
        points_image=xyz,
        dropped_invalid=int(n - np.count_nonzero(valid)),
        dropped_range=int(np.count_nonzero(valid & ~in_range)),
        dropped_self=int(np.count_nonzero(in_range & inside_self)),
    )


def encode_pointcloud2(
    points_sensor: np.ndarray, stamp_s: float, frame_id: str, height: int = 1
) -> bytes:
    """The inverse, for the simulated LiDAR: float32 x, y, z (+ 4 bytes of padding, as
    ouster-ros leaves room for intensity), ``height`` rows (organised when > 1)."""
    pts = np.asarray(points_sensor, dtype=np.float32).reshape(-1, 3)
    n = pts.shape[0]
    if height < 1 or n % height:
        raise ValueError(f"{n} points do not make {height} rows")
    width = n // height
    record = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("pad", "<f4")])
    record["x"], record["y"], record["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    PF = _TYPESTORE.types["sensor_msgs/msg/PointField"]
    Header = _TYPESTORE.types["std_msgs/msg/Header"]
    Time = _TYPESTORE.types["builtin_interfaces/msg/Time"]
    PC2 = _TYPESTORE.types[POINTCLOUD2]
    sec = int(stamp_s)
    msg = PC2(
        header=Header(stamp=Time(sec=sec, nanosec=round((stamp_s - sec) * 1e9)), frame_id=frame_id),
        height=height,
        width=width,
        fields=[PF(name=a, offset=4 * i, datatype=7, count=1) for i, a in enumerate("xyz")],
        is_bigendian=False,
        point_step=16,
        row_step=16 * width,
        data=np.frombuffer(record.tobytes(), dtype=np.uint8),
        is_dense=False,
    )
    return bytes(_TYPESTORE.serialize_cdr(msg, POINTCLOUD2))
