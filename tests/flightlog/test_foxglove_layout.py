"""config/foxglove-layout.json names only what the flight log holds.

A layout that plots a field the log does not have shows an empty panel and says nothing; so
every plotted message path is checked against the JSON schema of its topic (and its index
against the array's length), every 3D topic against the Foxglove topics written, every
colour field against the cloud's fields, and the followed frame against the frames sent.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from companion.flightlog import foxglove_scene
from companion.flightlog.log import SCHEMAS

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove-layout.json"
PATH = re.compile(r"^(?P<topic>/[\w/]+)\.(?P<field>\w+)(?:\[(?P<index>\d+)\])?$")


def _layout() -> dict:
    return json.loads(LAYOUT.read_text())


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def test_every_panel_in_the_tree_is_configured_and_every_configured_one_shown():
    layout = _layout()
    assert sorted(_leaves(layout["layout"])) == sorted(layout["configById"])


def test_every_plotted_path_is_a_field_of_the_log():
    plots = {k: v for k, v in _layout()["configById"].items() if k.startswith("Plot!")}
    assert len(plots) >= 3
    for panel, config in plots.items():
        for entry in config["paths"]:
            match = PATH.match(entry["value"])
            assert match, (panel, entry["value"])
            properties = SCHEMAS[match["topic"]]["properties"]
            field = properties.get(match["field"])
            assert field is not None, (panel, entry["value"])
            if match["index"] is None:
                assert field["type"] == "number", (panel, entry["value"])
            else:
                assert field["type"] == "array", (panel, entry["value"])
                assert int(match["index"]) < field.get("maxItems", 10**9), entry["value"]


def test_the_3d_panel_shows_written_topics_and_follows_a_sent_frame():
    (panel,) = [v for k, v in _layout()["configById"].items() if k.startswith("3D!")]
    assert set(panel["topics"]) <= set(foxglove_scene.TOPICS)
    assert {"/lidar/points", "/filter/obstacles", "/filter/scene", "/vehicle/path"} <= set(
        panel["topics"]
    )
    assert panel["followTf"] in (foxglove_scene.MAP, foxglove_scene.WORLD_NED,
                                 foxglove_scene.BODY_FRD)  # fmt: skip
    colour = panel["topics"]["/filter/obstacles"]["colorField"]
    assert colour in foxglove_scene.OBSTACLE_FIELD_NAMES
    assert panel["topics"]["/lidar/points"]["colorField"] in "xyz"
    (log,) = [v for k, v in _layout()["configById"].items() if k.startswith("Log!")]
    assert log["topicToRender"] in foxglove_scene.TOPICS
