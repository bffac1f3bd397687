"""Scene objects and scenario files are checked like the app's configuration: one line that
names the object and the key, exit 2; meshes beside the scenario; no start inside a wall."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import open3d as o3d
import pytest
import yaml

from companion.sim.campaign import Randomisation, randomise
from companion.sim.scenario import ScenarioError, load_scenario, seen_from_start
from companion.sim.scene import Scene, SceneError

GROUND = {"type": "plane", "z": 0.0, "size": 20}


def _scenario(tmp_path, scene: list, name: str = "s.yaml", **extra) -> str:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({"name": "s", "duration_s": 5.0, "scene": scene, **extra}))
    return str(path)


@pytest.mark.parametrize(
    ("obj", "expected"),
    [
        ({"type": "box", "center": [3, 0, -1]}, r"scene object 1 \(box\): size: Field required"),
        ({"type": "box", "center": [3, 0, -1], "size": [1, 1, 1], "colour": "red"},
         r"scene object 1 \(box\): colour: Extra inputs are not permitted"),
        ({"type": "box", "center": [3, 0, -1], "size": [1, -1, 1]},
         r"scene object 1 \(box\): size\.1: Input should be greater than 0"),
        ({"type": "cylinder", "center": "here", "radius": 1, "height": 2},
         r"scene object 1 \(cylinder\): center"),
        ({"type": "cylinder", "center": [3, 0, -1], "radius": 1, "height": 2, "axis": [0, 0, 0]},
         r"scene object 1 \(cylinder\): axis: Value error, axis must be a finite, non-zero"),
        ({"type": "sphere", "center": [3, 0, -1]},
         r"scene object 1 \(sphere\): type must be one of box, cylinder, capsule, plane, mesh"),
        ({"center": [3, 0, -1]}, r"scene object 1: needs a 'type'"),
    ],
)  # fmt: skip
def test_a_bad_object_is_one_line_naming_the_object_and_the_key(tmp_path, obj, expected) -> None:
    path = _scenario(tmp_path, [GROUND, obj])
    with pytest.raises(ScenarioError, match=expected) as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(path)


def test_a_bad_app_override_is_refused_at_load(tmp_path) -> None:
    path = _scenario(tmp_path, [GROUND], app={"cbf": {"kappa": -3}})
    with pytest.raises(ScenarioError, match=r"cbf\.kappa") as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
    path = _scenario(tmp_path, [GROUND], name="t.yaml", app={"cfb": {"kappa": 20}})
    with pytest.raises(ScenarioError, match="cfb"):
        load_scenario(path)


def test_a_mesh_is_found_beside_the_scenario_and_a_missing_one_is_named(tmp_path) -> None:
    folder = tmp_path / "scenes"
    folder.mkdir()
    box = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 1.0).translate([3.0, -0.5, -1.5])
    o3d.io.write_triangle_mesh(str(folder / "crate.ply"), box)
    path = _scenario(folder, [GROUND, {"type": "mesh", "file": "crate.ply"}])
    scenario = load_scenario(path)  # from whatever folder the process runs in
    scene = Scene(scenario.scene, threads=1)
    assert scene.distance(np.array([[2.0, 0.0, -1.0]]))[0] == pytest.approx(1.0, abs=1e-3)
    missing = _scenario(folder, [GROUND, {"type": "mesh", "file": "tree.ply"}], name="m.yaml")
    with pytest.raises(ScenarioError, match=r"scene object 1 \(mesh\): file 'tree.ply' not found"):
        load_scenario(missing)


def test_a_start_inside_an_object_or_against_a_wall_is_refused(tmp_path) -> None:
    # The start hovers at (0, 0, -1.3): a 4 m box around it contains it with 2 m to its walls.
    inside = _scenario(tmp_path, [GROUND, {"type": "box", "center": [0, 0, -1], "size": [4, 4, 4]}])
    with pytest.raises(ScenarioError, match="inside an object"):
        load_scenario(inside)
    near = _scenario(
        tmp_path, [GROUND, {"type": "box", "center": [0.3, 0, -1], "size": [0.2, 4, 4]}], "n.yaml"
    )
    with pytest.raises(ScenarioError, match=r"0\.20 m from a surface; it needs 0\.25 m"):
        load_scenario(near)
    below_ceiling = _scenario(tmp_path, [GROUND, {"type": "plane", "z": -1.4}], "c.yaml")
    with pytest.raises(ScenarioError, match="from a surface"):
        load_scenario(below_ceiling)


def test_rotated_boxes_oriented_cylinders_and_capsules_are_where_they_say() -> None:
    scene = Scene(
        [
            {"type": "box", "center": [0, 0, 0], "size": [4, 0.2, 1], "yaw_deg": 90},
            {"type": "cylinder", "center": [10, 0, 0], "radius": 0.1, "height": 4,
             "axis": [1, 1, 0]},
            {"type": "capsule", "center": [20, 0, 0], "radius": 0.005, "length": 6,
             "axis": [0, 1, 0]},
        ],
        threads=1,
    )  # fmt: skip
    # The box turned 90 deg lies along east: 2 m of it either side, 0.1 m thick along north.
    assert scene.distance(np.array([[0.5, 1.5, 0.0]]))[0] == pytest.approx(0.4, abs=1e-3)
    assert scene.clearance(np.array([[0.0, 1.9, 0.0]]))[0] < 0  # inside
    # The slanted cylinder: 1 m along its axis from the centre, 0.5 m across it.
    p = np.array([10.0, 0.0, 0.0]) + np.array([1, 1, 0]) / np.sqrt(2) + np.array([0, 0, 0.5])
    assert scene.distance(p[None])[0] == pytest.approx(0.4, abs=5e-3)
    # The wire: 1 cm thick, 3 m either side of its centre along east, round ends.
    assert scene.distance(np.array([[20.3, 2.0, 0.0]]))[0] == pytest.approx(0.295, abs=2e-3)
    assert scene.distance(np.array([[20.0, 3.5, 0.0]]))[0] == pytest.approx(0.495, abs=2e-3)
    hit = scene.cast(np.array([[20.0, 1.0, -1.0]]), np.array([[0.0, 0.0, 1.0]]))[0]
    assert hit == pytest.approx(0.995, abs=2e-3)  # a beam straight down finds the wire
    with pytest.raises(SceneError, match=r"scene object 0 \(plane\): z: Field required"):
        Scene([{"type": "plane"}])


def test_the_campaign_varies_the_wind_around_the_scenarios_own() -> None:
    base = load_scenario("forest").with_changes(wind_ned_m_s=(2.0, 0.0, 0.3))
    r = Randomisation(max_wind_m_s=0.5)
    rng = np.random.default_rng(0)
    for _ in range(10):
        wind = np.array(randomise(base, rng, r).wind_ned_m_s)
        assert np.linalg.norm(wind[:2] - [2.0, 0.0]) <= 0.5 + 1e-9
        assert wind[2] == pytest.approx(0.3)


def test_a_tight_room_runs_with_a_smaller_start_clearance(tmp_path) -> None:
    room = [
        GROUND,
        {"type": "plane", "z": -2.2, "size": 2.2},
        {"type": "box", "center": [1.2, 0, -1.1], "size": [0.2, 2.2, 2.2]},
        {"type": "box", "center": [-1.2, 0, -1.1], "size": [0.2, 2.2, 2.2]},
        {"type": "box", "center": [0, 1.2, -1.1], "size": [2.2, 0.2, 2.2]},
        {"type": "box", "center": [0, -1.2, -1.1], "size": [2.2, 0.2, 2.2]},
    ]
    path = _scenario(tmp_path, room, operator={"type": "none"})
    cmd = [sys.executable, "-m", "companion.cli", "campaign", path, "--runs", "1", "--fast",
           "--no-unfiltered", "--duration-s", "1", "--out", str(tmp_path / "c")]  # fmt: skip
    refused = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2
    assert "--start-clearance-m" in refused.stderr
    assert "Traceback" not in refused.stderr
    base = load_scenario(path)
    drawn = randomise(base, np.random.default_rng(0), Randomisation(min_start_clearance_m=0.5))
    start = np.array([*drawn.start.north_east_m, -drawn.altitude_m])
    assert Scene(drawn.scene, threads=1).clearance(start)[0] >= 0.5


def test_the_command_line_says_one_line_and_exits_2(tmp_path) -> None:
    path = _scenario(tmp_path, [GROUND, {"type": "box", "center": [3, 0, -1], "sise": [1, 1, 1]}])
    for mode in ([], ["--fast"]):
        proc = subprocess.run(
            [sys.executable, "-m", "companion.cli", "sim", path, *mode, "--out",
             str(tmp_path / "out")],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        assert "scene object 1 (box): size: Field required" in proc.stderr
        assert "sise: Extra inputs are not permitted" in proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_scenario_seen_from_its_start_keeps_every_distance(tmp_path) -> None:
    """PX4 SITL starts at its origin facing north: a scenario starting elsewhere is flown in
    its start's frame, and every object (a turned plane and mesh included) must stay where it
    was relative to the vehicle, or the truth's distances would be another scene's."""
    crate = o3d.geometry.TriangleMesh.create_box(1.0, 0.5, 2.0).translate([0.2, 0.1, -2.0])
    o3d.io.write_triangle_mesh(str(tmp_path / "crate.ply"), crate)
    scene = [
        {"type": "plane", "z": 0.0, "size": 12, "center_ne": [1.0, -2.0], "yaw_deg": 10},
        {"type": "plane", "z": -3.0, "size": 8},
        {"type": "box", "center": [6, 3, -1], "size": [0.3, 4, 2], "yaw_deg": 25},
        {"type": "cylinder", "center": [2, 6, -1.5], "radius": 0.05, "height": 3},
        {"type": "capsule", "center": [3, 1, -1.5], "radius": 0.005, "length": 4,
         "axis": [1, 2, 0.3]},
        {"type": "mesh", "file": "crate.ply", "offset": [-2, 3, 0], "yaw_deg": 40},
    ]  # fmt: skip
    path = _scenario(
        tmp_path, scene, start={"north_east_m": [1.5, -1.0], "yaw_deg": 120},
        operator={"type": "constant", "velocity_ned_m_s": [1.0, 0.5, -0.2]},
        wind_ned_m_s=[0.0, 2.0, 0.0],
    )  # fmt: skip
    original = load_scenario(path)
    turned = seen_from_start(original)
    assert turned.start.north_east_m == (0.0, 0.0)
    assert turned.start.yaw_deg == 0.0
    yaw = np.radians(120.0)
    to_start = np.array(
        [[np.cos(yaw), np.sin(yaw), 0.0], [-np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    )  # R(-yaw): world -> the start's frame
    points = np.random.default_rng(1).uniform([-5, -5, -3.5], [8, 8, 0.5], (400, 3))
    seen = (points - [1.5, -1.0, 0.0]) @ to_start.T
    before = Scene(original.scene, tmp_path, threads=1)
    after = Scene(turned.scene, tmp_path, threads=1)
    # A vertical cylinder is a 32-gon whose facets do not turn with the frame: up to
    # r (1 - cos(pi / 32)) = 0.24 mm apart at r = 5 cm. Everything else agrees to float32.
    np.testing.assert_allclose(after.distance(seen), before.distance(points), atol=3e-4)
    np.testing.assert_array_equal(after.clearance(seen) < 0, before.clearance(points) < 0)
    np.testing.assert_allclose(
        turned.operator.velocity_ned_m_s, to_start @ [1.0, 0.5, -0.2], atol=1e-12
    )
    np.testing.assert_allclose(turned.wind_ned_m_s, to_start @ [0.0, 2.0, 0.0], atol=1e-12)
    # The start's heading is the new north: what was ahead of the vehicle is now north of it.
    ahead = np.array([1.5, -1.0, -1.3]) + 2.0 * np.array([np.cos(yaw), np.sin(yaw), 0.0])
    assert after.distance(np.array([[2.0, 0.0, -1.3]]))[0] == pytest.approx(
        before.distance(ahead[None])[0], abs=2e-5
    )
