"""Scenes for the simulated LiDAR: boxes, cylinders, capsules, planes and meshes.

objects:
  - {type: box, center: [4, 0, -1], size: [0.4, 6, 2], yaw_deg: 30}   # NED, metres
  - {type: cylinder, center: [3, 2, -2], radius: 0.25, height: 4}      # vertical unless axis
  - {type: cylinder, center: [0, 3, -2], radius: 0.1, height: 3, axis: [1, 0, 1]}
  - {type: capsule, center: [2, 0, -1.5], radius: 0.005, length: 6, axis: [0, 1, 0]}  # a wire
  - {type: plane, z: 0.0, size: 40}                                    # the ground (NED z)
  - {type: mesh, file: tree.ply, offset: [1, 2, 0]}                    # beside the scenario

A plane is centred on ``center_ne`` (the origin unless told) and a plane or a mesh can be
turned by ``yaw_deg`` (a mesh about its file's origin, before its ``offset``), so that every
object can be seen from any frame (``seen_from``: the scene as PX4 SITL, which starts at its
origin facing north, must see a scenario whose start is elsewhere).

Each object is checked like the app's configuration (``extra`` keys, missing sizes, wrong
types: one line naming the object and the key). ``center`` is the middle of a box, cylinder or
capsule; ``height``/``length`` run along ``axis`` (the capsule's ``length`` is between its
end spheres' centres). A mesh's ``file`` is relative to the scenario file (``base``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import open3d as o3d
import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Field(gt=0.0)]


class SceneError(ValueError):
    pass


def yaw_matrix(yaw_rad: float) -> np.ndarray:
    """The rotation by ``yaw_rad`` about NED z (north towards east)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class _Object(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    def contains(self, points_ned: np.ndarray) -> np.ndarray:
        """Which of the (N, 3) points lie inside the object (a surface only: none)."""
        return np.zeros(len(points_ned), dtype=bool)

    def seen_from(self, origin_ned: np.ndarray, yaw_rad: float) -> _Object:
        """The same object in the frame whose origin is ``origin_ned`` and whose north is
        turned ``yaw_rad`` from this one's: a point ``p`` there is ``R(-yaw) (p - origin)``."""
        raise NotImplementedError


def _point_seen_from(point: Vec3, origin_ned: np.ndarray, yaw_rad: float) -> Vec3:
    p = yaw_matrix(-yaw_rad) @ (np.asarray(point, dtype=float) - origin_ned)
    return (float(p[0]), float(p[1]), float(p[2]))


def _along_axis_seen_from(obj, origin_ned: np.ndarray, yaw_rad: float):
    """A cylinder or capsule (a ``center`` and an ``axis``) seen from another frame."""
    a = yaw_matrix(-yaw_rad) @ np.asarray(obj.axis, dtype=float)
    return obj.model_copy(
        update={
            "center": _point_seen_from(obj.center, origin_ned, yaw_rad),
            "axis": (float(a[0]), float(a[1]), float(a[2])),
        }
    )


def _rotation_z_to(axis: Vec3) -> np.ndarray:
    """The rotation taking +z onto the unit ``axis`` (Rodrigues' formula)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ a)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(z, a)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _nonzero_axis(axis: Vec3) -> Vec3:
    if not all(math.isfinite(v) for v in axis) or math.hypot(*axis) < 1e-9:
        raise ValueError("axis must be a finite, non-zero vector")
    return axis


Axis = Annotated[Vec3, AfterValidator(_nonzero_axis)]  # the long axis's direction (NED)


class Box(_Object):
    type: Literal["box"]
    center: Vec3
    size: tuple[Positive, Positive, Positive]
    yaw_deg: float = 0.0  # about the vertical (NED z), through the centre

    def mesh(self, base: Path) -> o3d.geometry.TriangleMesh:
        mesh = o3d.geometry.TriangleMesh.create_box(*self.size)
        mesh.translate(-np.asarray(self.size) / 2)
        mesh.rotate(self._R(), center=np.zeros(3))
        return mesh.translate(np.asarray(self.center))

    def _R(self) -> np.ndarray:
        return yaw_matrix(math.radians(self.yaw_deg))

    def seen_from(self, origin_ned: np.ndarray, yaw_rad: float) -> Box:
        return self.model_copy(
            update={
                "center": _point_seen_from(self.center, origin_ned, yaw_rad),
                "yaw_deg": self.yaw_deg - math.degrees(yaw_rad),
            }
        )

    def contains(self, points_ned: np.ndarray) -> np.ndarray:
        local = (points_ned - np.asarray(self.center)) @ self._R()
        return (np.abs(local) < np.asarray(self.size) / 2).all(axis=1)


class Cylinder(_Object):
    type: Literal["cylinder"]
    center: Vec3
    radius: Positive
    height: Positive
    axis: Axis = (0.0, 0.0, 1.0)

    def mesh(self, base: Path) -> o3d.geometry.TriangleMesh:
        mesh = o3d.geometry.TriangleMesh.create_cylinder(self.radius, self.height, resolution=32)
        mesh.rotate(_rotation_z_to(self.axis), center=np.zeros(3))
        return mesh.translate(np.asarray(self.center))

    def contains(self, points_ned: np.ndarray) -> np.ndarray:
        along, across = _axial(points_ned, self.center, self.axis)
        return (np.abs(along) < self.height / 2) & (across < self.radius)

    def seen_from(self, origin_ned: np.ndarray, yaw_rad: float) -> Cylinder:
        return _along_axis_seen_from(self, origin_ned, yaw_rad)


class Capsule(_Object):
    """A cylinder with hemispherical ends: a wire, a cable, a branch."""

    type: Literal["capsule"]
    center: Vec3
    radius: Positive
    length: Annotated[float, Field(ge=0.0)]
    axis: Axis = (0.0, 0.0, 1.0)

    def mesh(self, base: Path) -> o3d.geometry.TriangleMesh:
        R = _rotation_z_to(self.axis)
        half = R @ np.array([0.0, 0.0, self.length / 2])
        mesh = o3d.geometry.TriangleMesh()
        if self.length > 0:
            mesh += o3d.geometry.TriangleMesh.create_cylinder(
                self.radius, self.length, resolution=16
            ).rotate(R, center=np.zeros(3))
        for end in (half, -half):
            mesh += o3d.geometry.TriangleMesh.create_sphere(self.radius, resolution=8).translate(
                end
            )
        return mesh.translate(np.asarray(self.center))

    def contains(self, points_ned: np.ndarray) -> np.ndarray:
        along, across = _axial(points_ned, self.center, self.axis)
        beyond = np.maximum(np.abs(along) - self.length / 2, 0.0)
        return np.hypot(beyond, across) < self.radius

    def seen_from(self, origin_ned: np.ndarray, yaw_rad: float) -> Capsule:
        return _along_axis_seen_from(self, origin_ned, yaw_rad)


class Plane(_Object):
    """A horizontal square slab 1 cm thick, its top at ``z``: the ground or a ceiling."""

    type: Literal["plane"]
    z: float
    size: Positive = 40.0
    center_ne: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0  # about the vertical through center_ne

    def mesh(self, base: Path) -> o3d.geometry.TriangleMesh:
        mesh = o3d.geometry.TriangleMesh.create_box(self.size, self.size, 0.01)
        mesh.translate([-self.size / 2, -self.size / 2, 0.0])
        if self.yaw_deg:
            mesh.rotate(yaw_matrix(math.radians(self.yaw_deg)), center=np.zeros(3))
        return mesh.translate([*self.center_ne, self.z])

    def seen_from(self, origin_ned: np.ndarray, yaw_rad: float) -> Plane:
        north, east, down = _point_seen_from((*self.center_ne, self.z), origin_ned, yaw_rad)
        return self.model_copy(
            update={
                "center_ne": (north, east),
                "z": down,
                "yaw_deg": self.yaw_deg - math.degrees(yaw_rad),
            }
        )


class Mesh(_Object):
    type: Literal["mesh"]
    file: str
    offset: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0  # about the file's own vertical axis, before the offset

    def path(self, base: Path) -> Path:
        return (base / self.file).resolve()

    def mesh(self, base: Path) -> o3d.geometry.TriangleMesh:
        path = self.path(base)
        if not path.is_file():
            raise SceneError(f"mesh file {self.file!r} not found (looked at {path})")
        mesh = o3d.io.read_triangle_mesh(str(path))
        if not mesh.has_triangles():
            raise SceneError(f"mesh {path} has no triangles (not a mesh Open3D can read?)")
        if self.yaw_deg:
            mesh.rotate(yaw_matrix(math.radians(self.yaw_deg)), center=np.zeros(3))
        return mesh.translate(np.asarray(self.offset))

    def seen_from(self, origin_ned: np.ndarray, yaw_rad: float) -> Mesh:
        # R(-yaw) (R(yaw_deg) p + offset - origin): turned by yaw_deg - yaw, then offset
        return self.model_copy(
            update={
                "offset": _point_seen_from(self.offset, origin_ned, yaw_rad),
                "yaw_deg": self.yaw_deg - math.degrees(yaw_rad),
            }
        )


SceneObject = Annotated[Box | Cylinder | Capsule | Plane | Mesh, Field(discriminator="type")]
_OBJECTS = TypeAdapter(list[SceneObject])
TYPES = "box, cylinder, capsule, plane, mesh"


def _axial(points: np.ndarray, center: Vec3, axis: Vec3) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    rel = points - np.asarray(center)
    along = rel @ a
    across = np.linalg.norm(rel - along[:, None] * a, axis=1)
    return along, across


def describe_errors(exc: ValidationError, objects: list, prefix: str = "scene") -> str:
    """One line per problem, naming the object (its index and type) and the key."""
    lines = []
    for e in exc.errors():
        loc = list(e["loc"])
        where = prefix
        if loc and isinstance(loc[0], int):
            i = loc.pop(0)
            kind = objects[i].get("type") if isinstance(objects[i], dict) else None
            where = f"{prefix} object {i}" + (f" ({kind})" if isinstance(kind, str) else "")
            if loc and loc[0] == kind:  # the discriminator's own level
                loc.pop(0)
        if e["type"] == "union_tag_invalid":
            msg = f"type must be one of {TYPES}, got {e['input'].get('type')!r}"
        elif e["type"] == "union_tag_not_found":
            msg = f"needs a 'type' ({TYPES})"
        else:
            msg = e["msg"]
        key = ".".join(str(p) for p in loc)
        lines.append(f"{where}: {key + ': ' if key else ''}{msg}")
    return "; ".join(lines)


def parse_objects(objects: object, prefix: str = "scene") -> list[SceneObject]:
    if not isinstance(objects, list):
        raise SceneError(f"{prefix}: a list of objects ({TYPES}), got {type(objects).__name__}")
    try:
        return _OBJECTS.validate_python(objects)
    except ValidationError as exc:
        raise SceneError(describe_errors(exc, objects, prefix)) from None


class Scene:
    def __init__(self, objects: list, base: Path = Path("."), threads: int = 0) -> None:
        # threads=0 lets Open3D use every core; the simulated LiDAR on a test machine passes 1
        # so that it does not take the cores the app's loop needs.
        self.threads = threads
        self.objects = parse_objects(objects)
        self.raycasting = o3d.t.geometry.RaycastingScene()
        self.meshes = []
        for i, obj in enumerate(self.objects):
            try:
                mesh = obj.mesh(base)
            except (SceneError, ValueError) as exc:
                raise SceneError(f"scene object {i} ({obj.type}): {exc}") from None
            self.meshes.append(mesh)
            self.raycasting.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))

    @staticmethod
    def load(path: str | Path, threads: int = 0) -> Scene:
        path = Path(path)
        data = yaml.safe_load(path.read_text())
        if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
            raise SceneError(f"{path}: a scene is a mapping with a list of 'objects'")
        return Scene(data["objects"], path.parent, threads)

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance along each unit ray to the first surface (inf when none)."""
        rays32 = np.empty((len(directions), 6), dtype=np.float32)
        rays32[:, :3] = origins
        rays32[:, 3:] = directions
        return self.cast_prepared(rays32).astype(np.float64)

    def cast_prepared(self, rays: np.ndarray) -> np.ndarray:
        """``cast`` for an (N, 6) float32 C-contiguous array of [origin, unit direction] rows,
        without copies: float32 distances (inf when none), the caller's to change."""
        hits = self.raycasting.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.threads)
        return hits["t_hit"].numpy()

    def distance(self, points_ned: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest surface of the scene (metres)."""
        query = o3d.core.Tensor(np.asarray(points_ned, dtype=np.float32).reshape(-1, 3))
        return self.raycasting.compute_distance(query, nthreads=self.threads).numpy().astype(float)

    def clearance(self, points_ned: np.ndarray) -> np.ndarray:
        """Distance to the nearest surface, negative inside a solid object (a box, cylinder
        or capsule; a mesh counts as surfaces only)."""
        p = np.asarray(points_ned, dtype=float).reshape(-1, 3)
        inside = np.zeros(len(p), dtype=bool)
        for obj in self.objects:
            inside |= obj.contains(p)
        d = self.distance(p)
        return np.where(inside, -d, d)

    def closest_point(self, point_ned: np.ndarray) -> np.ndarray:
        """The point of the scene's surfaces nearest to ``point_ned``."""
        query = o3d.core.Tensor(np.asarray(point_ned, dtype=np.float32).reshape(1, 3))
        found = self.raycasting.compute_closest_points(query, nthreads=self.threads)
        return found["points"].numpy().astype(float)[0]
