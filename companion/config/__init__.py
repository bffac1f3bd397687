"""Loading and validating the YAML configuration into the core's typed parameters.

The schema (key names, types, unknown keys) is checked with pydantic; the physical rules
(p0 < 0, kappa > 0, ...) live in one place, the core dataclasses of ``core/params.py``, and
their errors are reported here under the YAML key they came from. Every error names the file,
the key and the value, and the program refuses to start on any of them.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from ..core.params import CBFParams, ControllerGains, FilterParams, ParameterError
from .rules import cross_field_errors, is_simulator
from .schema import FoxgloveLiveSection, PerceptionSection, Settings

__all__ = [
    "CBF_KEYS",
    "CONTROLLER_KEYS",
    "DEFAULT_CONFIG_PATH",
    "FILTER_KEYS",
    "ConfigError",
    "CoreParams",
    "FoxgloveLiveSection",
    "PerceptionSection",
    "Settings",
    "StrictLoader",
    "core_params",
    "is_simulator",
    "load_settings",
    "parse_settings",
]

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[2] / "config" / "default.yaml"


class ConfigError(ValueError):
    """The configuration cannot be used; the message lists every problem found."""


class CoreParams(BaseModel):
    """The validated core parameters a program runs with."""

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True)

    settings: Settings
    cbf: CBFParams
    filter: FilterParams
    controller: ControllerGains

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.settings.loop.rate_hz


T = TypeVar("T")


def _build(
    factory: Callable[..., T], keys: dict[str, str], values: dict[str, Any], errors: list[str]
) -> T | None:
    """Construct a core dataclass; report a ParameterError under the YAML key it came from."""
    try:
        return factory(**values)
    except ParameterError as exc:
        base, _, index = exc.field.partition("[")
        key = keys.get(base, base) + (f"[{index}" if index else "")
        errors.append(f"{key} = {exc.value!r}: {exc.reason}")
        return None


# Where each core parameter comes from in the YAML: (core field, section, key). The one table
# both the values and the names in error messages are read from.
CBF_KEYS = (
    ("mass", "vehicle", "mass_kg"), ("g", "vehicle", "gravity_m_s2"), ("eps", "cbf", "eps_m"),
    ("p0", "cbf", "p0"), ("p1", "cbf", "p1"), ("gamma", "cbf", "gamma"),
    ("kappa", "cbf", "kappa"), ("delta_v", "cbf", "obstacle_speed_margin_m_s"),
    ("delta_a", "cbf", "obstacle_accel_margin_m_s2"), ("sectors", "cbf", "sectors"),
)  # fmt: skip
FILTER_KEYS = (
    ("alpha1", "cbf", "alpha1"), ("alpha1_recovery", "cbf", "alpha1_recovery"),
    ("recovery_below_h1", "cbf", "recovery_below_h1"), ("alpha2", "thrust_barrier", "alpha2"),
    ("eps_T_n", "thrust_barrier", "eps_T_n"), ("weights", "filter", "weights"),
    ("rate_limit_rad_s", "filter", "rate_limit_rad_s"),
    ("thrust_limits_n", "filter", "thrust_limits_n"),
    ("constraint_tolerance", "filter", "constraint_tolerance"),
    ("max_qp_iterations", "filter", "max_qp_iterations"), ("smoothing", "filter", "smoothing"),
    ("max_rate_rad_s", "filter", "max_rate_rad_s"),
)  # fmt: skip
CONTROLLER_KEYS = tuple((name, "controller", name) for name in ("K_x", "K_v", "k_R", "k_T"))


def _from_table(factory, table, settings: Settings, errors: list[str]):
    keys = {field: f"{section}.{key}" for field, section, key in table}
    values = {}
    for field, section, key in table:
        value = getattr(getattr(settings, section), key)
        values[field] = tuple(value) if isinstance(value, list) else value
    return _build(factory, keys, values, errors)


def core_params(settings: Settings) -> CoreParams:
    """Turn schema-valid settings into core parameters, raising ConfigError on bad values."""
    errors: list[str] = []
    s = settings
    cbf = _from_table(CBFParams, CBF_KEYS, s, errors)
    filt = _from_table(FilterParams, FILTER_KEYS, s, errors)
    gains = _from_table(ControllerGains, CONTROLLER_KEYS, s, errors)
    errors += cross_field_errors(s)
    if errors or cbf is None or filt is None or gains is None:
        raise ConfigError("\n".join(errors))
    return CoreParams(settings=settings, cbf=cbf, filter=filt, controller=gains)


def _format_validation_error(exc: ValidationError) -> list[str]:
    lines = []
    for err in exc.errors():
        key = ".".join(str(part) for part in err["loc"]) or "(top level)"
        lines.append(f"{key}: {err['msg']} (got {err.get('input')!r})")
    return lines


def parse_settings(data: object, source: str = "<config>") -> CoreParams:
    """Validate a parsed YAML document (a mapping) into core parameters."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        settings = Settings.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(
            f"{source}: invalid configuration:\n  " + "\n  ".join(_format_validation_error(exc))
        ) from None
    try:
        return core_params(settings)
    except ConfigError as exc:
        lines = str(exc).splitlines()
        raise ConfigError(f"{source}: invalid configuration:\n  " + "\n  ".join(lines)) from None


def load_settings(path: str | Path | None = None) -> CoreParams:
    """Read and validate a YAML configuration file (the default one when ``path`` is None)."""
    file = Path(path) if path is not None else DEFAULT_CONFIG_PATH
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read configuration: {exc.strerror}") from None
    try:
        data = yaml.load(text, Loader=StrictLoader)  # a SafeLoader: no arbitrary objects
    except yaml.YAMLError as exc:
        raise ConfigError(f"{file}: not valid YAML: {exc}") from None
    return parse_settings(data, str(file))


class StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, with two of YAML 1.1's traps closed.

    A key given twice in one mapping is an error (PyYAML keeps the last: a second ``cbf:``
    section silently replaced the first). And numbers are read as YAML 1.2 reads them:
    ``1.0e9`` and ``1e-3`` are floats (YAML 1.1 wants ``1.0e+9``, and read these as strings,
    which the schema then refused as "not a valid number").
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[object, yaml.Node] = {}
        for key_node, _value in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                first = seen[key].start_mark
                raise yaml.constructor.ConstructorError(
                    "while reading a mapping",
                    node.start_mark,
                    f"key {key!r} appears twice (first at line {first.line + 1}); PyYAML would "
                    "silently keep the last",
                    key_node.start_mark,
                )
            seen[key] = key_node
        return super().construct_mapping(node, deep)


StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)
