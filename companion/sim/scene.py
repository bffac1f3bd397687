"""Scenes for the simulated LiDAR: boxes, cylinders, planes and meshes from a YAML file.

objects:
  - {type: box, center: [4, 0, -1], size: [0.4, 6, 2]}          # NED, metres
  - {type: cylinder, center: [3, 2, -2], radius: 0.25, height: 4}  # vertical axis
  - {type: plane, z: 0.0, size: 40}                              # the ground (NED z)
  - {type: mesh, file: tree.ply, offset: [1, 2, 0]}
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import yaml


class SceneError(ValueError):
    pass


def _mesh(obj: dict, base: Path) -> o3d.geometry.TriangleMesh:
    kind = obj.get("type")
    if kind == "box":
        size = np.asarray(obj["size"], dtype=float)
        mesh = o3d.geometry.TriangleMesh.create_box(*size)
        mesh.translate(np.asarray(obj["center"], dtype=float) - size / 2)
    elif kind == "cylinder":
        mesh = o3d.geometry.TriangleMesh.create_cylinder(
            float(obj["radius"]), float(obj["height"]), resolution=32
        )
        mesh.translate(np.asarray(obj["center"], dtype=float))
    elif kind == "plane":
        size = float(obj.get("size", 40.0))
        mesh = o3d.geometry.TriangleMesh.create_box(size, size, 0.01)
        mesh.translate([-size / 2, -size / 2, float(obj["z"])])
    elif kind == "mesh":
        mesh = o3d.io.read_triangle_mesh(str(base / obj["file"]))
        if not mesh.has_triangles():
            raise SceneError(f"mesh {obj['file']} has no triangles")
        mesh.translate(np.asarray(obj.get("offset", [0, 0, 0]), dtype=float))
    else:
        raise SceneError(f"unknown object type {kind!r} (box, cylinder, plane, mesh)")
    return mesh


class Scene:
    def __init__(self, objects: list[dict], base: Path = Path("."), threads: int = 0) -> None:
        # threads=0 lets Open3D use every core; the simulated LiDAR on a test machine passes 1
        # so that it does not take the cores the app's loop needs.
        self.threads = threads
        self.raycasting = o3d.t.geometry.RaycastingScene()
        self.meshes = []
        for obj in objects:
            mesh = _mesh(obj, base)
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
        rays = o3d.core.Tensor(rays32, dtype=o3d.core.Dtype.Float32)
        hits = self.raycasting.cast_rays(rays, nthreads=self.threads)
        return hits["t_hit"].numpy().astype(np.float64)

    def distance(self, points_ned: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest surface of the scene (metres)."""
        query = o3d.core.Tensor(np.asarray(points_ned, dtype=np.float32).reshape(-1, 3))
        return self.raycasting.compute_distance(query, nthreads=self.threads).numpy().astype(float)

    def closest_point(self, point_ned: np.ndarray) -> np.ndarray:
        """The point of the scene's surfaces nearest to ``point_ned``."""
        query = o3d.core.Tensor(np.asarray(point_ned, dtype=np.float32).reshape(1, 3))
        found = self.raycasting.compute_closest_points(query, nthreads=self.threads)
        return found["points"].numpy().astype(float)[0]
