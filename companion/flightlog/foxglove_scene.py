"""The flight log's records as Foxglove's own messages, for its 3D panel (foxglove-sdk).

The flight log keeps writing its JSON topics (``/control``, ``/obstacles``, ``/cloud``,
``/events``: the plot panel reads those, and ``companion plot`` and older tools read them
as before). From them this module derives messages in Foxglove's schemas, built with
``foxglove.messages`` (the SDK's classes, whose ``get_schema()`` is the protobuf schema the
flight log registers, so nothing here is a hand-written schema):

  /tf                 FrameTransforms: ``map`` (ENU, z up, REP 103) -> ``world_ned`` (the
                      app's NED frame, a fixed rotation) -> ``base_link_frd`` (the vehicle's
                      body frame: PX4's FRD, at the odometry's pose), on every /control.
  /vehicle/pose       PoseInFrame of ``base_link_frd`` in ``world_ned``, at SCENE_RATE_HZ.
  /vehicle/path       SceneUpdate: the path flown, a line strip of points 0.05 m apart.
  /filter/obstacles   PointCloud in ``world_ned``: the filter's obstacle set, each point with
                      its weight in h1 (``core/cbf.py``, ``obstacle_weights``; the weights of
                      one row sum to 1) and its row (sector).
  /filter/scene       SceneUpdate: the eps sphere round the vehicle (red once h1 < 0), the
                      virtual obstacle (17) and the arrow from the vehicle to it.
  /lidar/points       PointCloud in ``world_ned``: the decimated scan of /cloud.
  /log                Log: the /events (faults and yields as warnings), for the Log panel.

Frames follow what a ROS/PX4 engineer expects: a viewer set to ``map`` sees z up, the
vehicle's ``base_link_frd`` is PX4's body frame; everything the app computes is drawn in
``world_ned`` where it was computed, so no point is converted by hand.

Runs on the flight log's writer thread, never in the loop.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
from foxglove import messages as fm

from ..core.frames import quat_from_rot

SCENE_RATE_HZ = 20.0  # /vehicle/pose, /filter/scene: a 3D view needs no more
PATH_RATE_HZ = 1.0
PATH_SPACING_M = 0.05
PATH_MAX_POINTS = 4_000  # then every other point is dropped: a long flight stays cheap

MAP, WORLD_NED, BODY_FRD = "map", "world_ned", "base_link_frd"

# p_map = Q p_ned: swap north/east, flip down. A half turn about (1, 1, 0) / sqrt(2).
NED_TO_ENU = fm.Quaternion(x=math.sqrt(0.5), y=math.sqrt(0.5), z=0.0, w=0.0)

# Foxglove topic -> its message class (the schema the flight log registers for it).
TOPICS: dict[str, type] = {
    "/tf": fm.FrameTransforms,
    "/vehicle/pose": fm.PoseInFrame,
    "/vehicle/path": fm.SceneUpdate,
    "/filter/obstacles": fm.PointCloud,
    "/filter/scene": fm.SceneUpdate,
    "/lidar/points": fm.PointCloud,
    "/log": fm.Log,
}

_F32 = fm.PackedElementFieldNumericType.Float32
_XYZ = [fm.PackedElementField(name=n, offset=4 * k, type=_F32) for k, n in enumerate("xyz")]
OBSTACLE_FIELD_NAMES = ("x", "y", "z", "weight", "sector")  # float32 each, in this order
_OBSTACLE_FIELDS = [
    fm.PackedElementField(name=n, offset=4 * k, type=_F32)
    for k, n in enumerate(OBSTACLE_FIELD_NAMES)
]
_WARNING_EVENTS = ("fault", "hold", "yield", "refused", "stale", "lost", "stopped", "error")


def timestamp(t_s: float) -> fm.Timestamp:
    sec = math.floor(t_s)
    return fm.Timestamp(sec=int(sec), nsec=min(round((t_s - sec) * 1e9), 999_999_999))


def quaternion_of(R: np.ndarray) -> fm.Quaternion:
    w, x, y, z = quat_from_rot(np.asarray(R, dtype=np.float64).reshape(3, 3)).tolist()
    return fm.Quaternion(x=x, y=y, z=z, w=w)


def _vec(p) -> fm.Vector3:
    return fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _point(p) -> fm.Point3:
    return fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _pose(position, orientation: fm.Quaternion | None = None) -> fm.Pose:
    return fm.Pose(position=_vec(position), orientation=orientation or fm.Quaternion(w=1.0))


def _color(r: float, g: float, b: float, a: float = 1.0) -> fm.Color:
    return fm.Color(r=r, g=g, b=b, a=a)


def _points(record: dict) -> np.ndarray:
    """A record's ``points_ned_m`` as (N, 3): an ndarray from the loop, lists from a file."""
    points = record.get("points_ned_m")
    if points is None:
        return np.zeros((0, 3))
    return np.asarray(points, dtype=np.float64).reshape(-1, 3)


def _finite(values) -> bool:
    return values is not None and all(v is not None and math.isfinite(v) for v in values)


def point_cloud(t_s: float, points_ned: np.ndarray, extra: list[np.ndarray] | None = None,
                fields: list | None = None) -> fm.PointCloud:  # fmt: skip
    """Points (N, 3) in ``world_ned`` with optional extra float32 columns, packed."""
    columns = [np.asarray(points_ned, dtype=np.float32).reshape(-1, 3)]
    columns += [np.asarray(c, dtype=np.float32).reshape(-1, 1) for c in extra or []]
    packed = np.ascontiguousarray(np.hstack(columns), dtype=np.float32)
    return fm.PointCloud(
        timestamp=timestamp(t_s),
        frame_id=WORLD_NED,
        pose=_pose((0.0, 0.0, 0.0)),
        point_stride=4 * packed.shape[1],
        fields=fields or _XYZ,
        data=packed.tobytes(),
    )


class FoxgloveScene:
    """Derives the Foxglove topics above from the flight log's records, one at a time.

    ``eps_m``: the barrier's safety distance (drawn round the vehicle); ``vehicle_radius_m``:
    the hull, drawn inside it.
    """

    def __init__(self, eps_m: float, vehicle_radius_m: float = 0.0) -> None:
        self.eps_m = float(eps_m)
        self.vehicle_radius_m = float(vehicle_radius_m)
        self._last_scene_s = -math.inf
        self._last_path_s = -math.inf
        self._path: list[tuple[float, float, float]] = []

    def messages(self, topic: str, t_s: float, record: dict) -> Iterator[tuple[str, object]]:
        """(Foxglove topic, message) pairs for one flight-log record (none for most)."""
        if topic == "/control":
            yield from self._control(t_s, record)
        elif topic == "/obstacles":
            yield from self._obstacles(t_s, record)
        elif topic == "/cloud":
            yield "/lidar/points", point_cloud(t_s, _points(record))
        elif topic == "/events":
            yield "/log", self._log(t_s, record)

    def _control(self, t_s: float, c: dict) -> Iterator[tuple[str, object]]:
        position = c.get("position_ned_m")
        R = c.get("R_body_to_ned")
        if not _finite(position) or not _finite(R) or len(R) != 9:
            return
        stamp = timestamp(t_s)
        attitude = quaternion_of(np.asarray(R))
        yield "/tf", fm.FrameTransforms(transforms=[
            fm.FrameTransform(timestamp=stamp, parent_frame_id=MAP, child_frame_id=WORLD_NED,
                              translation=_vec((0.0, 0.0, 0.0)), rotation=NED_TO_ENU),
            fm.FrameTransform(timestamp=stamp, parent_frame_id=WORLD_NED,
                              child_frame_id=BODY_FRD, translation=_vec(position),
                              rotation=attitude),
        ])  # fmt: skip
        self._extend_path(position)
        if t_s - self._last_path_s >= 1.0 / PATH_RATE_HZ:
            self._last_path_s = t_s
            yield "/vehicle/path", self._path_update(stamp)
        if t_s - self._last_scene_s < 1.0 / SCENE_RATE_HZ:
            return
        self._last_scene_s = t_s
        yield (
            "/vehicle/pose",
            fm.PoseInFrame(timestamp=stamp, frame_id=WORLD_NED, pose=_pose(position, attitude)),
        )
        yield "/filter/scene", self._filter_scene(stamp, position, c)

    def _filter_scene(self, stamp: fm.Timestamp, position, c: dict) -> fm.SceneUpdate:
        h1 = c.get("h1")
        unsafe = h1 is not None and h1 < 0.0
        spheres = [
            fm.SpherePrimitive(
                pose=_pose((0.0, 0.0, 0.0)),
                size=_vec([2.0 * self.eps_m] * 3),
                color=_color(0.9, 0.1, 0.1, 0.35) if unsafe else _color(0.2, 0.6, 1.0, 0.2),
            )
        ]
        if self.vehicle_radius_m > 0.0:
            spheres.append(fm.SpherePrimitive(
                pose=_pose((0.0, 0.0, 0.0)), size=_vec([2.0 * self.vehicle_radius_m] * 3),
                color=_color(0.1, 0.1, 0.1, 0.6),
            ))  # fmt: skip
        entities = [
            fm.SceneEntity(timestamp=stamp, frame_id=BODY_FRD, id="eps", frame_locked=True,
                           spheres=spheres, metadata=[fm.KeyValuePair(key="eps_m",
                                                                      value=f"{self.eps_m:g}")])
        ]  # fmt: skip
        virtual = c.get("virtual_obstacle_ned_m")
        if _finite(virtual):
            offset = np.asarray(virtual, dtype=np.float64) - np.asarray(position)
            length = float(np.linalg.norm(offset))
            arrows = []
            if length > 1e-6:
                arrows.append(fm.ArrowPrimitive(
                    pose=_pose(position, _quaternion_along(offset / length)),
                    shaft_length=max(length - 0.1, 0.0), shaft_diameter=0.03,
                    head_length=min(0.1, length), head_diameter=0.08,
                    color=_color(1.0, 0.55, 0.0, 0.9),
                ))  # fmt: skip
            entities.append(fm.SceneEntity(
                timestamp=stamp, frame_id=WORLD_NED, id="virtual_obstacle",
                spheres=[fm.SpherePrimitive(pose=_pose(virtual), size=_vec([0.15] * 3),
                                            color=_color(1.0, 0.55, 0.0, 1.0))],
                arrows=arrows,
                metadata=[fm.KeyValuePair(key="h1", value=f"{h1}")],
            ))  # fmt: skip
        else:  # no obstacle: nothing to draw, and nothing stale left drawn
            return fm.SceneUpdate(
                deletions=[fm.SceneEntityDeletion(
                    timestamp=stamp, type=fm.SceneEntityDeletionType.MatchingId,
                    id="virtual_obstacle",
                )],
                entities=entities,
            )  # fmt: skip
        return fm.SceneUpdate(entities=entities)

    def _extend_path(self, position) -> None:
        p = (float(position[0]), float(position[1]), float(position[2]))
        if self._path and math.dist(p, self._path[-1]) < PATH_SPACING_M:
            return
        self._path.append(p)
        if len(self._path) > PATH_MAX_POINTS:
            self._path = self._path[::2]

    def _path_update(self, stamp: fm.Timestamp) -> fm.SceneUpdate:
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            pose=_pose((0.0, 0.0, 0.0)),
            thickness=0.03,
            points=[_point(p) for p in self._path],
            color=_color(0.1, 0.8, 0.3, 1.0),
        )
        entity = fm.SceneEntity(timestamp=stamp, frame_id=WORLD_NED, id="path", lines=[line])
        return fm.SceneUpdate(entities=[entity])

    def _obstacles(self, t_s: float, record: dict) -> Iterator[tuple[str, object]]:
        points = _points(record)
        n = len(points)
        weights = record.get("weights")
        rows = record.get("rows")
        if weights is None or rows is None or len(weights) != n or len(rows) != n:
            weights, rows = [math.nan] * n, [0] * n  # an older log's record: points only
        # None: a weight the JSON round trip made null (NaN)
        weights = np.array([math.nan if w is None else w for w in weights], dtype=np.float64)
        yield "/filter/obstacles", point_cloud(t_s, points, [weights, rows], _OBSTACLE_FIELDS)

    def _log(self, t_s: float, record: dict) -> fm.Log:
        name = str(record.get("event", ""))
        detail = record.get("detail") or {}
        text = name + "".join(f" {k}={v}" for k, v in detail.items())
        warning = any(word in name for word in _WARNING_EVENTS)
        return fm.Log(
            timestamp=timestamp(t_s),
            level=fm.LogLevel.Warning if warning else fm.LogLevel.Info,
            message=text,
            name="companion",
        )


def _quaternion_along(direction: np.ndarray) -> fm.Quaternion:
    """The rotation taking +x (an arrow's axis) onto the unit vector ``direction``."""
    x = np.array((1.0, 0.0, 0.0))
    axis = np.cross(x, direction)
    s, c = float(np.linalg.norm(axis)), float(x @ direction)
    if s < 1e-9:
        return fm.Quaternion(w=1.0) if c > 0 else fm.Quaternion(x=0.0, y=0.0, z=1.0, w=0.0)
    half = math.atan2(s, c) / 2.0
    axis = axis / s * math.sin(half)
    return fm.Quaternion(x=float(axis[0]), y=float(axis[1]), z=float(axis[2]),
                         w=math.cos(half))  # fmt: skip
