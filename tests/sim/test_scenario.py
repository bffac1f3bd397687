from __future__ import annotations

import numpy as np
import pytest

from companion.sim.operators import ScriptedOperator
from companion.sim.scenario import ScenarioError, built_in_names, load_scenario
from companion.sim.scene import Scene


def test_built_in_scenarios_load_and_their_scenes_build() -> None:
    assert {"hallway", "forest"} <= set(built_in_names())
    for name in ("hallway", "forest"):
        s = load_scenario(name)
        scene = Scene(s.scene, threads=1)
        start = np.array([*s.start.north_east_m, -s.altitude_m])
        assert scene.distance(start)[0] > 1.0  # nobody starts inside a tree


def test_a_bad_scenario_names_the_key(tmp_path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nduration_s: -1\nscene: []\noperator: {type: teleport}\n")
    with pytest.raises(ScenarioError, match="duration_s") as info:
        load_scenario(str(path))
    assert "operator.type" in str(info.value)
    with pytest.raises(ScenarioError, match="hallway"):
        load_scenario("no-such-scenario")


def test_the_adversary_steers_at_the_nearest_obstacle_then_the_ground_then_the_ceiling() -> None:
    s = load_scenario("forest")
    scene = Scene(
        [
            {"type": "plane", "z": 0.0},
            {"type": "cylinder", "center": [0.0, 3.0, -2.0], "radius": 0.2, "height": 4.0},
        ],
        threads=1,
    )
    op = ScriptedOperator(s.operator, scene)
    here = np.array([0.0, 0.0, -1.5])
    v = np.array(op.command(0.1, here).velocity_m_s)
    assert op.phase == "nearest"
    assert v / np.linalg.norm(v) == pytest.approx([0.0, 1.0, 0.0], abs=0.05)  # at the trunk
    assert np.linalg.norm(v) == pytest.approx(s.operator.speed_m_s)
    assert op.command(s.operator.switch_s + 0.1, here).velocity_m_s[2] > 0  # into the ground
    assert op.phase == "ground"
    assert op.command(3 * s.operator.switch_s + 0.1, here).velocity_m_s[2] < 0  # the ceiling
    assert op.phase == "ceiling"


def test_a_lidar_is_given_as_beams_x_columns() -> None:
    from companion.sim.scenario import LidarSpec

    assert LidarSpec.parse("32x512") == LidarSpec(beams=32, columns=512)
    assert LidarSpec.parse("16X256").label == "16x256"
    for bad in ("32", "32x", "axb", "4x512", "64x99999", "32x512x2"):
        with pytest.raises(ScenarioError, match="BEAMSxCOLUMNS"):
            LidarSpec.parse(bad)
    assert load_scenario("hallway").lidar.label == "64x1024"  # an OS0-64 unless told
