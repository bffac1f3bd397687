"""The voxel map: walls within a voxel, free-space clearing, field of view, nearest set."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.core.frames import rotation_from_euler_frd
from companion.perception.pointcloud import CloudFilter, decode_pointcloud2, encode_pointcloud2
from companion.perception.transform import Extrinsics, PoseHistory, sensor_to_world
from companion.perception.voxel_map import MapConfig, VoxelMap, voxel_centers, voxel_keys
from companion.sim.lidar import LidarModel, SimulatedLidar
from companion.sim.scene import Scene

POSE = (np.array([0.0, 0.0, -1.3]), np.eye(3))
MODEL = LidarModel(columns=512, range_noise_m=0.005)


def scan_into(
    vmap: VoxelMap, scene: Scene, position=POSE[0], R=POSE[1], model: LidarModel = MODEL
) -> None:
    lidar = SimulatedLidar(scene, model)
    raw = lidar.scan(position, R)
    # A wire alone in space is a blind scan to perception (pointcloud.py); the map takes it.
    cloud = decode_pointcloud2(
        encode_pointcloud2(raw, 0.0, "s", model.beams), CloudFilter(min_usable_share=0.0)
    )
    world = sensor_to_world(cloud.points_sensor, Extrinsics.identity(), position, R)
    vmap.integrate(world, position, R, cloud.ranges_m, cloud.points_image)


WALL = {"type": "box", "center": [4.0, 0.0, -1.5], "size": [0.4, 6.0, 3.0]}
PILLAR = {"type": "cylinder", "center": [-3.0, 2.0, -2.0], "radius": 0.25, "height": 4.0}


def test_walls_and_pillars_appear_where_they_are_within_a_voxel():
    vmap = VoxelMap()
    scan_into(vmap, Scene([WALL, PILLAR]))
    occ = vmap.occupied_centers()
    wall = occ[(np.abs(occ[:, 1]) < 2.5) & (occ[:, 0] > 2.0)]
    assert wall.size
    assert np.abs(wall[:, 0] - 3.8).max() <= 0.2  # the wall's near face is at x = 3.8
    pillar = occ[np.hypot(occ[:, 0] + 3.0, occ[:, 1] - 2.0) < 1.0]
    assert pillar.size
    r = np.hypot(pillar[:, 0] + 3.0, pillar[:, 1] - 2.0)
    assert np.abs(r - 0.25).max() <= 0.2 * np.sqrt(2) / 2 + 0.05


def test_a_person_who_walks_away_is_cleared_but_the_wall_behind_stays():
    person = {"type": "box", "center": [2.0, 0.0, -1.0], "size": [0.4, 0.4, 1.8]}
    ground = {"type": "plane", "z": 0.0}
    vmap = VoxelMap()
    for _ in range(3):
        scan_into(vmap, Scene([WALL, person, ground]))

    def near_person(occ: np.ndarray) -> np.ndarray:
        close = np.linalg.norm(occ[:, :2] - [2.0, 0.0], axis=1) < 0.4
        return occ[close & (occ[:, 2] < -0.25)]  # above the ground voxels

    assert near_person(vmap.occupied_centers()).size
    for _ in range(6):
        scan_into(vmap, Scene([WALL, ground]))
    occ = vmap.occupied_centers()
    assert not near_person(occ).size
    assert occ[(occ[:, 0] > 3.5) & (np.abs(occ[:, 1]) < 0.5)].size  # the wall, once occluded


def test_what_is_outside_the_field_of_view_is_kept():
    """Straight above the sensor (beyond its 45 degree half-FOV) nothing is seen free."""
    ceiling = {"type": "box", "center": [0.0, 0.0, -3.0], "size": [0.6, 0.6, 0.2]}
    floor = {"type": "plane", "z": 0.0, "size": 40}
    vmap = VoxelMap()
    scan_into(vmap, Scene([ceiling, floor]), position=np.array([4.0, 0.0, -1.3]))  # from afar
    assert (vmap.occupied_centers()[:, 2] < -2.5).any()
    for _ in range(5):  # now right below it, seeing only the floor (a scan of nothing is blind)
        scan_into(vmap, Scene([floor]), position=np.array([0.0, 0.0, -1.3]))
    assert (vmap.occupied_centers()[:, 2] < -2.5).any()


def test_nearest_returns_the_closest_occupied_voxels():
    vmap = VoxelMap()
    scan_into(vmap, Scene([WALL, PILLAR]))
    occ = vmap.occupied_surface(POSE[0])
    near = vmap.nearest(POSE[0], 50)
    assert near.shape == (50, 3)
    d_near = np.linalg.norm(near - POSE[0], axis=1).max()
    others = np.linalg.norm(occ - POSE[0], axis=1)
    assert np.sort(others)[49] == pytest.approx(d_near)


def test_pose_history_interpolates_at_the_stamp():
    poses = PoseHistory()
    from companion.core.frames import rotation_from_euler_frd

    poses.add(1.0, np.zeros(3), rotation_from_euler_frd(0, 0, 0.0))
    poses.add(2.0, np.array([2.0, 0, 0]), rotation_from_euler_frd(0, 0, 1.0))
    x, R = poses.at(1.25)
    np.testing.assert_allclose(x, [0.5, 0, 0])
    np.testing.assert_allclose(R, rotation_from_euler_frd(0, 0, 0.25), atol=1e-12)
    assert poses.at(0.5) is None
    assert poses.at(2.5) is None


def test_extrinsics_place_points_in_the_world():
    ext = Extrinsics(np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), np.array([0.1, 0, -0.1]))
    world = sensor_to_world(np.array([[1.0, 0, 0]]), ext, np.array([10.0, 0, -2.0]), np.eye(3))
    np.testing.assert_allclose(world, [[10.1, 1.0, -2.1]])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.integers(-40, 40), min_size=0, max_size=30), min_size=1, max_size=6))
def test_merging_hits_keeps_the_map_what_a_union_of_every_scan_would_be(scans) -> None:
    """The sorted-merge of a scan's voxels equals the plain set union with hit counting."""
    vmap = VoxelMap(MapConfig(voxel_m=1.0, max_evidence=100.0, window_m=1e6))
    counts: dict[int, int] = {}
    for scan in scans:
        points = np.array([[x, -x / 2, x / 3] for x in scan], dtype=float).reshape(-1, 3) + 0.5
        vmap.integrate(points, np.zeros(3), np.eye(3))
        for key in np.unique(voxel_keys(np.floor(points) + 0.5, 1.0)) if scan else []:
            counts[int(key)] = counts.get(int(key), 0) + 1
    assert np.all(np.diff(vmap.keys) > 0)
    assert dict(zip(vmap.keys.tolist(), vmap.evidence.tolist(), strict=True)) == counts
    np.testing.assert_allclose(vmap.centers, voxel_centers(vmap.keys, 1.0))


@pytest.mark.parametrize("offset_cm", range(0, 21))
def test_the_surface_kept_is_the_measured_one_whatever_the_grid_alignment(offset_cm) -> None:
    """A wall whose face is 0.00-0.20 m off the 0.2 m grid: the nearest point handed on is
    within 2 cm of the true distance (voxel centres were up to 0.17 m nearer or farther)."""
    face_m = 3.0 + offset_cm / 100.0
    wall = {"type": "box", "center": [face_m + 0.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]}
    vmap = VoxelMap()
    for _ in range(3):
        scan_into(vmap, Scene([wall]))
    for surface in (vmap.occupied_surface(), vmap.occupied_surface(POSE[0])):  # mean, box
        nearest = np.linalg.norm(surface - POSE[0], axis=1).min()
        assert nearest == pytest.approx(face_m, abs=0.02)
        on_face = surface[np.abs(surface[:, 1]) < 2.0]
        assert np.abs(on_face[:, 0] - face_m).max() <= 0.02  # on the face, not behind it


# World 6000160's slab (a canopy 4.6-5.0 m up), and the vehicle's last 0.4 s beside its
# lower edge as the campaign flew it (climbing at 0.45-0.64 m/s): there it came to 0.43 m.
SLAB_6000160 = {"type": "box", "center": [0.310, 10.277, -4.793], "size": [2.192, 2.192, 0.4],
                "yaw_deg": 98.72}  # fmt: skip


@pytest.mark.parametrize("offset_cm", range(0, 20, 2))
def test_beside_an_edge_the_point_handed_on_is_the_edge_not_the_faces_mean(offset_cm) -> None:
    """Level with a slab's lower edge the nearest surface is the edge, while the mean of the
    side face's points in its voxel lies up to half a voxel above it: the map's nearest mean
    is 0.8-8.4 cm farther than the truth over these grid offsets, the nearest point of each
    voxel's box (module docstring, "Edges") -0.4 to +1.4 cm. Held to 2 cm either way."""
    shift = offset_cm / 100.0 * np.array([1.0, 0.7, 0.3])
    slab = dict(SLAB_6000160, center=list(np.add(SLAB_6000160["center"], shift)))
    scene, end = Scene([slab]), np.array([-1.219, 11.515, -4.519]) + shift
    vmap = VoxelMap()
    for back in range(5, -1, -1):
        scan_into(vmap, scene, end - back * np.array([0.0, 0.013, -0.045]), np.eye(3))
    true = float(scene.distance(end[None])[0])
    box = np.linalg.norm(vmap.occupied_surface(end) - end, axis=1).min()
    assert abs(box - true) <= 0.02, (box, true)
    mean = np.linalg.norm(vmap.occupied_surface() - end, axis=1).min()
    assert mean >= box  # the mean is never the nearer of the two here


def test_a_wire_s_points_slide_with_the_vehicle_and_never_jump():
    """A 1 cm wire 0.2 m below and 1.4 m ahead, passed along: each voxel's point handed on is
    the nearest of its box, so it moves no more than the vehicle does (the projection onto a
    convex set is 1-Lipschitz) and the nearest is the wire's true distance (at most 4 cm
    nearer: the 1 cm range noise's spread along the beams). The ellipsoid's
    support point, tried first, jumped from one end of a voxel's segment to the other as the
    vehicle crossed its perpendicular (docstring, "Why a nearest point")."""
    wire = {"type": "capsule", "center": [1.43, 0.0, -1.1], "radius": 0.005, "length": 12.0,
            "axis": [0.0, 1.0, 0.0]}  # fmt: skip
    scene = Scene([wire])
    model = LidarModel(columns=1024, range_noise_m=0.01)
    vmap = VoxelMap()
    for y in np.linspace(-0.5, 0.5, 11):
        scan_into(vmap, scene, np.array([0.0, y, -1.3]), np.eye(3), model)
    before = None
    for y in np.arange(-0.25, 0.25, 0.01):
        here = np.array([0.0, y, -1.3])
        points = vmap.occupied_surface(here)
        nearest = np.linalg.norm(points - here, axis=1).min()
        true = float(scene.distance(here[None])[0])
        assert -0.04 <= nearest - true <= 0.02, (y, nearest, true)
        if before is not None:
            assert np.linalg.norm(points - before, axis=1).max() <= 0.0101, y
        before = points


WIRE_3000171 = {  # the campaign's world 3000171: a 1 cm wire 1.02 m above the ground
    "type": "capsule",
    "center": [2.935, 2.248, -1.025],
    "radius": 0.005,
    "length": 15.14,
    "axis": [-0.3825, 0.924, 0.0],
}


@pytest.mark.parametrize("height_above_m", [0.1, 0.2, 0.3])
def test_a_wire_flown_at_stays_mapped_scan_after_scan(height_above_m):
    """World 3000171's wire, flown at as the campaign flew it (yaw 31.6 deg, 0.1 m per scan).
    The beams beside a 1 cm wire reach the ground, so every scan also "sees through" the
    voxel the wire is in; the wire came and went from the map every other scan (1.26 m away
    mapped at 1.42, 1.16 at 1.81) and the filter's nearest obstacle with it. Within 1.5 m
    the mapped wire must be where it is, every scan."""
    model = LidarModel(columns=1024, range_noise_m=0.01)
    scene, wire = Scene([WIRE_3000171, {"type": "plane", "z": 0.0}]), Scene([WIRE_3000171])
    R = rotation_from_euler_frd(0.0, np.radians(-2.0), np.radians(31.6))
    start = np.array([3.8, -5.26, -1.025 - height_above_m])
    vmap, late = VoxelMap(), []
    for i in range(16):
        position = start + i * np.array([0.105, 0.016, 0.0])
        scan_into(vmap, scene, position, R, model)
        true = float(wire.distance(position)[0])
        occupied = vmap.occupied_surface(position)  # as the filter is handed it
        on_wire = occupied[wire.distance(occupied) < 0.1]
        mapped = np.linalg.norm(on_wire - position, axis=1).min() if on_wire.size else np.inf
        if true < 1.5 and mapped > true + 0.05:
            late.append((round(true, 2), round(float(mapped), 2)))
    assert not late, late


@pytest.mark.parametrize(
    "jump_ned", [(0.4, -0.2, 0.0), (1.37, -2.05, 0.13), (-0.09, 0.11, -0.04), (3.0, 0.5, 0.0)]
)
def test_a_map_shifted_by_an_estimator_reset_is_the_same_world_in_the_new_frame(jump_ned):
    """The estimate jumps by J and says so: the map moved by J holds every surface it held
    (a wall ahead, a pillar behind, a slab's edge above), each as near the vehicle, now at
    its position + J, as it was (within the 2 cm the map keeps; exactly on the grid's steps),
    with its evidence and hold."""
    jump = np.array(jump_ned)
    slab = dict(SLAB_6000160, center=[3.0, -3.0, -2.6])  # its lower edge 1.1 m up
    scene = Scene([WALL, PILLAR, slab])
    vmap = VoxelMap()
    for _ in range(3):
        scan_into(vmap, scene)
    moved = vmap.shifted(jump)
    on_grid = np.allclose(jump / 0.2, np.round(jump / 0.2))
    # Voxels merge (a face on a grid plane fills two layers), but no surface is lost.
    assert moved.occupied().sum() <= vmap.occupied().sum()
    gaps = np.array([np.linalg.norm(moved.surface - p, axis=1).min() for p in vmap.surface + jump])
    assert gaps.max() <= (1e-9 if np.allclose(jump / 0.2, np.round(jump / 0.2)) else 0.2)
    assert moved.occupied().sum() >= 0.5 * vmap.occupied().sum()
    here = POSE[0]
    before = vmap.occupied_surface(here)
    after = moved.occupied_surface(here + jump)
    for near in (WALL, PILLAR, slab):
        part = Scene([near])
        true_m = float(part.distance(here[None])[0])
        mask_before = part.distance(before) < 0.3
        mask_after = part.distance(after - jump) < 0.3
        d_before = np.linalg.norm(before[mask_before] - here, axis=1).min()
        d_after = np.linalg.norm(after[mask_after] - (here + jump), axis=1).min()
        assert d_after == pytest.approx(d_before, abs=1e-9 if on_grid else 0.02)
        if near is WALL:  # in front, within the map's 2 cm of the truth
            assert d_after == pytest.approx(true_m, abs=0.02)
    np.testing.assert_allclose(moved.centers, voxel_centers(moved.keys, 0.2))
    assert np.all(np.diff(moved.keys) > 0)  # sorted and unique, as integrate() needs
    # The next scan, from where the estimate now says the vehicle is, adds to it.
    moved_scene = Scene(
        [
            dict(WALL, center=list(np.add(WALL["center"], jump))),
            dict(PILLAR, center=list(np.add(PILLAR["center"], jump))),
            dict(slab, center=list(np.add(slab["center"], jump))),
        ]
    )
    scan_into(moved, moved_scene, here + jump)
    scan_into(vmap, scene, here)  # the same scan had there been no reset
    d = np.linalg.norm(moved.occupied_surface(here + jump) - (here + jump), axis=1).min()
    d_unmoved = np.linalg.norm(vmap.occupied_surface(here) - here, axis=1).min()
    assert d == pytest.approx(d_unmoved, abs=0.02)
