"""Configuration: Table II defaults, and refusal of unknown keys, wrong types, bad values."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from companion.config import DEFAULT_CONFIG_PATH, ConfigError, load_settings, parse_settings
from companion.core.params import CBFParams, ControllerGains, FilterParams


def test_default_file_is_table_ii_and_the_paper_vehicle():
    params = load_settings(DEFAULT_CONFIG_PATH)
    # Table II but the poles (4, 3, 3) (the paper's (3, 2, 1)), kappa 100 (the paper's 20) and
    # a row per sector (the paper's one h1): docs/design.md, "How close a pilot may pass",
    # "One kappa" and "Sectors".
    assert params.cbf == CBFParams(2.58, 9.81, 0.5, -4.0, -3.0, 40.0, 100.0, sectors=6)
    f = params.filter
    assert (f.alpha1, f.alpha2, f.eps_T_n) == (3.0, 5.0, 7.5)
    assert params.control_period_s == pytest.approx(0.01)


def test_default_file_agrees_with_code_defaults():
    """The YAML and the dataclass defaults must not drift apart."""
    params = load_settings(DEFAULT_CONFIG_PATH)
    assert params.cbf == replace(CBFParams(), p0=-4.0, p1=-3.0, kappa=100.0, sectors=6)
    # The app smooths the QP's answer by default; the library's default is the paper's (23).
    assert params.filter == replace(
        FilterParams(),
        alpha1=3.0,
        smoothing=4.0,
        max_rate_rad_s=8.0,
        alpha1_recovery=5.0,
        recovery_below_h1=-0.5,
    )
    assert params.controller == ControllerGains()
    # Two keys apart: the file is for PX4 SITL (a simulator, engaged on the operator's
    # request); the code's defaults are a vehicle's (the pilot's switch).
    sitl = {"px4": {"simulation": True, "engage": "operator"}}
    assert parse_settings(sitl).settings == params.settings
    code = parse_settings({}).settings.px4
    assert (code.simulation, code.engage) == (False, "pilot")


@pytest.mark.parametrize(
    ("doc", "key", "value"),
    [
        ({"cbf": {"p0": 0.0}}, "cbf.p0", "0.0"),
        ({"cbf": {"p1": 2.0}}, "cbf.p1", "2.0"),
        ({"cbf": {"kappa": 0.0}}, "cbf.kappa", "0.0"),
        ({"cbf": {"gamma": -1.0}}, "cbf.gamma", "-1.0"),
        ({"cbf": {"eps_m": -0.5}}, "cbf.eps_m", "-0.5"),
        ({"cbf": {"alpha1": 0.0}}, "cbf.alpha1", "0.0"),
        ({"cbf": {"alpha1_recovery": 0.5}}, "cbf.alpha1_recovery", "0.5"),
        ({"cbf": {"recovery_below_h1": 0.2}}, "cbf.recovery_below_h1", "0.2"),
        ({"vehicle": {"mass_kg": -2.58}}, "vehicle.mass_kg", "-2.58"),
        ({"thrust_barrier": {"eps_T_n": -1.0}}, "thrust_barrier.eps_T_n", "-1.0"),
        ({"thrust_barrier": {"alpha2": 0.0}}, "thrust_barrier.alpha2", "0.0"),
        ({"filter": {"weights": [1.0, 1.0, 0.0, 1.0]}}, "filter.weights[2]", "0.0"),
        ({"filter": {"thrust_limits_n": [50.0, 2.0]}}, "filter.thrust_limits_n", "50.0"),
        ({"controller": {"k_R": 0.0}}, "controller.k_R", "0.0"),
        ({"cbf": {"kappa": float("nan")}}, "cbf.kappa", "nan"),
        (
            {"cbf": {"obstacle_speed_margin_m_s": -0.3}},
            "cbf.obstacle_speed_margin_m_s",
            "-0.3",
        ),
        ({"px4": {"actuation_lag_s": 0.03, "rate_lag_s": 0.08}}, "px4.rate_lag_s", "0.08"),
        (
            {"cbf": {"obstacle_accel_margin_m_s2": float("inf")}},
            "cbf.obstacle_accel_margin_m_s2",
            "inf",
        ),
    ],
)
def test_impossible_values_are_refused_naming_key_and_value(doc, key, value):
    with pytest.raises(ConfigError) as info:
        parse_settings(doc, "test.yaml")
    message = str(info.value)
    assert "test.yaml" in message
    assert key in message
    assert value in message


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"cbf": {"kapa": 20.0}}, "cbf.kapa"),
        ({"cbff": {}}, "cbff"),
        ({"cbf": {"kappa": "20"}}, "cbf.kappa"),
        ({"cbf": {"kappa": True}}, "cbf.kappa"),
        ({"filter": {"max_qp_iterations": 40.5}}, "filter.max_qp_iterations"),
        ({"filter": {"weights": [1.0, 1.0]}}, "filter.weights"),
        ({"loop": {"rate_hz": 0.0}}, "loop.rate_hz"),
        ({"loop": {"rate_hz": 5000.0}}, "loop.rate_hz"),
    ],
)
def test_unknown_keys_and_wrong_types_are_refused(doc, key):
    with pytest.raises(ConfigError) as info:
        parse_settings(doc, "test.yaml")
    assert key in str(info.value)


def test_every_problem_of_a_file_is_listed(tmp_path: Path):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"cbf": {"p0": 1.0}, "controller": {"k_T": -1.0}}))
    with pytest.raises(ConfigError) as info:
        load_settings(path)
    assert "cbf.p0" in str(info.value)
    assert "controller.k_T" in str(info.value)


def test_unreadable_and_malformed_files(tmp_path: Path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_settings(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("cbf: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_settings(broken)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_settings(scalar)


def test_rate_up_to_250_hz_and_beyond_is_accepted():
    assert parse_settings({"loop": {"rate_hz": 250.0}}).control_period_s == pytest.approx(0.004)


VEHICLE_URL = "serial:///dev/ttyTHS1:921600"
JOYSTICK_ENGAGE = {"source": "joystick", "joystick": {"engage_button": "BTN_START"}}


@pytest.mark.parametrize(
    ("doc", "says"),
    [
        ({"px4": {"engage": "auto"}}, "px4.engage = auto arms and takes off by itself"),
        ({"px4": {"engage": "pilot"}, "filter": {"enabled": False}}, "filter.enabled = False"),
        (
            {"px4": {"engage": "pilot"}, "operator": {"allow_fault_injection": True}},
            "operator.allow_fault_injection",
        ),
        ({"px4": {"engage": "operator"}}, "needs the joystick's engage button"),
        (
            {"px4": {"engage": "operator"}, "teleop": {"source": "zenoh"}},
            "needs the joystick's engage button",
        ),
    ],
)
def test_on_a_vehicle_link_nothing_arms_or_engages_by_itself(doc, says):
    doc = {**doc, "px4": {**doc.get("px4", {}), "connection_url": VEHICLE_URL}}
    with pytest.raises(ConfigError) as info:
        parse_settings(doc)
    assert says in str(info.value)


@pytest.mark.parametrize(
    "doc",
    [
        {"px4": {"engage": "pilot"}},
        {"px4": {"engage": "operator"}, "teleop": JOYSTICK_ENGAGE},
        {
            "px4": {
                "engage": "auto",
                "connection_url": "udpin://127.0.0.1:14540",
                "simulation": True,
            }
        },
    ],
)
def test_explicit_engagement_or_a_simulator_is_accepted(doc):
    doc = {**doc, "px4": {"connection_url": VEHICLE_URL, **doc["px4"]}}
    assert parse_settings(doc).settings.px4.engage == doc["px4"]["engage"]


def test_a_zenoh_config_file_must_exist_and_parse(tmp_path: Path):
    broken = tmp_path / "broken.json5"
    broken.write_text("{ transport: { link: { tls: { enable_mtls: maybe } } } }")
    doc = {
        "perception": {"zenoh_config_file": str(tmp_path / "missing.json5")},
        "teleop": {"zenoh": {"config_file": str(broken)}},
    }
    with pytest.raises(ConfigError) as info:
        parse_settings(doc)
    text = str(info.value)
    assert "perception.zenoh_config_file: no such file" in text
    assert "teleop.zenoh.config_file" in text
    assert "not a valid Zenoh configuration" in text


def test_the_shipped_zenoh_files_parse():
    zenoh_dir = DEFAULT_CONFIG_PATH.parent / "zenoh"
    files = sorted(zenoh_dir.glob("*.json5"))
    assert len(files) == 4
    for f in files:
        parse_settings({"teleop": {"zenoh": {"config_file": str(f)}}})


def test_the_teleop_key_names_one_ground_station():
    for key in ("companion", "companion/teleop/*", "companion/**"):
        with pytest.raises(ConfigError, match="ground station's own key"):
            parse_settings({"teleop": {"zenoh": {"key": key}}})


NOT_A_ROTATION = {
    "scaled": [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]],
    "reflection": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
    "zeros": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
}


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"controller": {"K_v": [0.0, 0.0, 0.0]}}, "controller.K_v[0]"),
        ({"controller": {"K_x": [7.0, 0.0, 10.0]}}, "controller.K_x[1]"),
        ({"obstacles": {"static_points_ned": [[1.0, float("nan"), 0.0]]}}, "static_points_ned"),
        ({"obstacles": {"estimate_sigmas": -1.0}}, "obstacles.estimate_sigmas"),
        ({"obstacles": {"max_estimate_margin_m": float("inf")}}, "obstacles.max_estimate_margin_m"),
        *[
            ({"perception": {"sensor_rotation_body": R}}, "perception.sensor_rotation_body")
            for R in NOT_A_ROTATION.values()
        ],
        ({"perception": {"min_range_m": 60.0, "max_range_m": 50.0}}, "perception.min_range_m"),
        (
            {
                "perception": {
                    "self_box_min_m": [0.3, -0.3, -0.3],
                    "self_box_max_m": [-0.3, 0.3, 0.1],
                }
            },
            "perception.self_box_min_m[0]",
        ),
        ({"perception": {"key": ""}}, "perception.key"),
        ({"perception": {"key": "**"}}, "perception.key"),
        ({"perception": {"key": "ouster/*"}}, "perception.key"),
        ({"perception": {"key": "a//b"}}, "perception.key"),
        ({"perception": {"ros2_topic": "ouster/points"}}, "perception.ros2_topic"),
        ({"perception": {"ros2_topic": "/ouster//points"}}, "perception.ros2_topic"),
        ({"perception": {"ros2_topic": "/ouster/points/*"}}, "perception.ros2_topic"),
        ({"perception": {"ros2_topic": "/2d/points"}}, "perception.ros2_topic"),
        ({"perception": {"ros2_domain": 233}}, "perception.ros2_domain"),
        ({"perception": {"enabled": True, "key": None}}, "perception.key and perception.ros2"),
        ({"perception": {"listen": ["garbage"]}}, "perception.listen[0]"),
        ({"perception": {"connect": ["tcp/10.0.0.1"]}}, "perception.connect[0]"),
        ({"perception": {"connect": ["tcp/10.0.0.1:99999"]}}, "perception.connect[0]"),
        ({"teleop": {"zenoh": {"connect": ["bogus/1.2.3.4:7447"]}}}, "teleop.zenoh.connect[0]"),
        ({"cbf": {"eps_m": 100.0}}, "cbf.eps_m"),
        ({"perception": {"voxel_m": 100.0}}, "perception.voxel_m"),
        ({"operator": {"bind_address": "not an address"}}, "operator.bind_address"),
    ],
)
def test_configurations_that_should_not_start_are_refused(doc, key):
    """Issue 13, item 9: each of these was accepted by check-config."""
    with pytest.raises(ConfigError) as info:
        parse_settings(doc, "test.yaml")
    assert key in str(info.value)


@pytest.mark.parametrize(
    "endpoint", ["tcp/192.168.1.10:7447", "tls/[fe80::1]:7447", "udp/localhost:7447"]
)
def test_good_endpoints_and_rotations_are_accepted(endpoint):
    c, s_ = 0.7071, 0.7071  # rounded as a user writes it: a 45 degree yaw
    rotation = [[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]
    doc = {"perception": {"connect": [endpoint], "sensor_rotation_body": rotation}}
    assert parse_settings(doc).settings.perception.connect == [endpoint]


def test_a_key_given_twice_is_refused(tmp_path: Path):
    """PyYAML keeps the last: a second ``cbf:`` silently replaced the first."""
    path = tmp_path / "twice.yaml"
    path.write_text("cbf:\n  eps_m: 0.5\nvehicle:\n  mass_kg: 2.0\ncbf:\n  eps_m: 0.1\n")
    with pytest.raises(ConfigError, match="'cbf' appears twice"):
        load_settings(path)


def test_numbers_in_yaml_1_2_notation_are_numbers(tmp_path: Path):
    """``1.0e9`` is a string to YAML 1.1, and was refused as "not a valid number"."""
    path = tmp_path / "numbers.yaml"
    path.write_text("vehicle:\n  mass_kg: 2.58e0\ncbf:\n  obstacle_speed_margin_m_s: 1e-1\n")
    params = load_settings(path)
    assert params.settings.vehicle.mass_kg == 2.58
    assert params.settings.cbf.obstacle_speed_margin_m_s == pytest.approx(0.1)
    path.write_text("vehicle:\n  mass_kg: 1.0e9\n")
    assert load_settings(path).settings.vehicle.mass_kg == 1.0e9


LOOPBACK = "udpin://127.0.0.1:14540"  # mavlink-router in front of a vehicle looks like this


@pytest.mark.parametrize(
    ("doc", "says"),
    [
        ({"px4": {"engage": "auto"}}, "only allowed with px4.simulation: true"),
        ({"filter": {"enabled": False}}, "filter.enabled = False"),
        ({"operator": {"allow_fault_injection": True}}, "operator.allow_fault_injection"),
        (
            {"operator": {"port": 24542}, "teleop": {"source": "operator"}},
            "the UDP operator channel has no authentication and must not steer a vehicle",
        ),
    ],
)
def test_the_loopback_alone_is_no_simulator(doc, says):
    """Issue 13, items 5 and 6: a UDP URL on 127.0.0.1 used to allow all of these."""
    doc = {**doc, "px4": {"connection_url": LOOPBACK, **doc.get("px4", {})}}
    with pytest.raises(ConfigError, match=says):
        parse_settings(doc)
    simulator = {**doc, "px4": {**doc["px4"], "simulation": True}}
    assert parse_settings(simulator).settings.px4.simulation


def test_a_simulator_is_reached_over_the_loopback():
    with pytest.raises(ConfigError, match=r"px4\.simulation = True: a simulator is reached"):
        parse_settings({"px4": {"simulation": True, "connection_url": VEHICLE_URL}})


@pytest.mark.parametrize("address", ["0.0.0.0", "192.168.1.5", "::"])
def test_the_operator_channel_is_bound_to_the_loopback_only(address):
    """Issue 13, item 5: bound to 0.0.0.0 anyone on the network could steer."""
    for px4 in ({"simulation": True}, {}):
        with pytest.raises(ConfigError, match="bound to the loopback only"):
            parse_settings({"px4": px4, "operator": {"bind_address": address, "port": 24542}})


def test_the_rmw_zenoh_topic_and_the_bridge_key_subscribe_side_by_side():
    from companion.perception.cloud_keys import cloud_keys

    pc = parse_settings(
        {"perception": {"ros2_topic": "/ouster/points", "ros2_domain": 7}}, "t.yaml"
    ).settings.perception
    assert cloud_keys(pc.key, pc.ros2_topic, pc.ros2_domain) == [
        "ouster/points",
        "7/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/*",
    ]
    only = parse_settings(
        {"perception": {"key": None, "ros2_topic": "/drone1/ouster/points"}}, "t.yaml"
    ).settings.perception
    assert cloud_keys(only.key, only.ros2_topic, only.ros2_domain) == [
        "0/drone1/ouster/points/sensor_msgs::msg::dds_::PointCloud2_/*"
    ]
