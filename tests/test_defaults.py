"""One home for each default: the schema (companion/config/schema.py, which reads the paper's values
from the core's dataclasses) is where a default lives; config/default.yaml is checked against
it, key by key, so that the file a user reads says what the program does."""

from __future__ import annotations

import dataclasses

import yaml

from companion import config
from companion.config import DEFAULT_CONFIG_PATH, Settings, StrictLoader
from companion.core.params import CBFParams, ControllerGains, FilterParams

# What config/default.yaml sets apart from the schema: it is the configuration for PX4 SITL on
# this machine (the schema's defaults are the vehicle's safe ones). Each says so in the file.
SITL_OVERRIDES = {
    "px4.engage": "operator",  # the schema's is the pilot's Offboard switch
    "px4.simulation": True,  # simulator-only features; PX4 must confirm it (app/connect.py)
}


def _flatten(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.update(_flatten(value, path))
        else:
            out[path] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def test_default_yaml_names_every_setting_with_the_schemas_value():
    schema = _flatten(Settings().model_dump(mode="json"))
    shipped = _flatten(yaml.load(DEFAULT_CONFIG_PATH.read_text(), Loader=StrictLoader))
    assert sorted(set(schema) - set(shipped)) == [], "settings the file does not show"
    assert sorted(set(shipped) - set(schema)) == [], "keys the schema does not know"
    differing = {key: shipped[key] for key in schema if shipped[key] != schema[key]}
    assert differing == SITL_OVERRIDES


def test_every_core_parameter_comes_from_one_yaml_key():
    for factory, table in (
        (CBFParams, config.CBF_KEYS),
        (FilterParams, config.FILTER_KEYS),
        (ControllerGains, config.CONTROLLER_KEYS),
    ):
        fields = [f.name for f in dataclasses.fields(factory) if f.name != "min_thrust_direction_n"]
        assert sorted(name for name, _, _ in table) == sorted(fields)
        keys = [(section, key) for _, section, key in table]
        assert len(set(keys)) == len(keys)


def test_where_the_product_keeps_the_papers_value_it_reads_it_from_the_core():
    s = Settings()
    paper = {
        "vehicle.mass_kg": CBFParams.mass, "cbf.eps_m": CBFParams.eps,
        "cbf.gamma": CBFParams.gamma,
        "thrust_barrier.alpha2": FilterParams.alpha2,
        "thrust_barrier.eps_T_n": FilterParams.eps_T_n,
    }  # fmt: skip
    for path, value in paper.items():
        section, key = path.split(".")
        assert getattr(getattr(s, section), key) == value, path
    # The product's departures from Table II, each set once in the schema with its reason.
    assert (s.cbf.p1, s.cbf.kappa, s.cbf.sectors) != (CBFParams.p1, CBFParams.kappa, 1)
    assert (s.cbf.p0, s.cbf.alpha1) != (CBFParams.p0, FilterParams.alpha1)
