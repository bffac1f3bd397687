"""Scenario files: the scene, the start pose, the operator, the duration, wind and model
mismatch. ``hallway`` (experiment A) and ``forest`` (experiment B) are built in
(``companion/sim/scenarios/``); any YAML file with the same keys is a scenario too.

A scenario is checked whole when it is loaded, as the app's configuration is: every scene
object (``scene.py``), the ``app:`` overrides (as the app would parse them), mesh files
(relative to the scenario file; a missing one is named), and the start: the hover point above
``start`` at ``altitude_m`` must be clear of every surface by ``vehicle_radius_m``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..config import ConfigError, parse_settings
from .scene import Mesh, Scene, SceneError, parse_objects, yaw_matrix

BUILT_IN = Path(__file__).resolve().parent / "scenarios"

Vec3 = tuple[float, float, float]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StartSpec(_Spec):
    north_east_m: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0


class OperatorSpec(_Spec):
    """constant: one NED velocity throughout (experiment A). adversarial: steers at the
    nearest obstacle surface, then the ground, then the ceiling, switching every
    ``switch_s`` (experiment B). path: follows ``path_ned_m`` (NED waypoints, the first
    where the flight begins) at up to ``speed_m_s`` and stops at its end, as a pilot flying a
    planner's path would (``path_follower.py``); the run ends a second after the goal. none:
    no teleop at all (the vehicle must hover)."""

    type: Literal["constant", "adversarial", "path", "none"] = "constant"
    velocity_ned_m_s: Vec3 = (1.0, 0.0, 0.0)
    speed_m_s: Annotated[float, Field(gt=0.0, le=10.0)] = 1.5
    switch_s: Annotated[float, Field(gt=0.0)] = 6.0
    rate_hz: Annotated[float, Field(gt=0.0, le=100.0)] = 20.0
    path_ned_m: tuple[Vec3, ...] = ()
    path_clearance_m: float | None = None  # the clearance it was planned with (reported)

    @model_validator(mode="after")
    def _path_given(self) -> OperatorSpec:
        if self.type == "path" and len(self.path_ned_m) < 2:
            raise ValueError("a path operator needs path_ned_m: two or more NED waypoints")
        return self


class TruthSpec(_Spec):
    """The simulated vehicle's truth, which the app does not know (model mismatch)."""

    mass_kg: Annotated[float, Field(gt=0.0)] = 2.58
    hover_throttle: Annotated[float, Field(gt=0.05, lt=0.95)] = 0.5
    # none: no estimator error of its own; the estimate is the truth in fast mode, and in
    # full mode (processes) PX4's EKF fed the simulated LiDAR-inertial odometry that the app
    # forwards (sim/odometry_publisher.py, sim/vision_estimator.py). sih: it drifts as PX4's
    # EKF did on SIH's GPS (sim/estimator_error.py), and the map is registered with it
    estimator: Literal["none", "sih"] = "none"


class LidarSpec(_Spec):
    """The simulated sensor (an OS0-64 at 1024 columns unless told). Fewer beams or columns
    make a campaign cheaper; ``companion bench sim`` measures what that changes."""

    beams: Annotated[int, Field(ge=8, le=256)] = 64
    columns: Annotated[int, Field(ge=64, le=4096)] = 1024
    vertical_fov_deg: Annotated[float, Field(gt=0.0, le=180.0)] = 90.0
    max_range_m: Annotated[float, Field(gt=0.0)] = 50.0
    range_noise_m: Annotated[float, Field(ge=0.0)] = 0.01

    @staticmethod
    def parse(text: str) -> LidarSpec:
        """``BEAMSxCOLUMNS``, as in ``--lidar 32x512``."""
        try:
            beams, columns = (int(v) for v in text.lower().split("x"))
            return LidarSpec(beams=beams, columns=columns)
        except (ValueError, ValidationError):
            raise ScenarioError(
                f"--lidar {text!r}: give BEAMSxCOLUMNS, beams 8-256, columns 64-4096 (e.g. 32x512)"
            ) from None

    @property
    def label(self) -> str:
        return f"{self.beams}x{self.columns}"


class Scenario(_Spec):
    name: str
    description: str = ""
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)]
    altitude_m: Annotated[float, Field(gt=0.2, le=50.0)] = 1.3
    start: StartSpec = StartSpec()
    operator: OperatorSpec = OperatorSpec()
    wind_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    gust_std_m_s: Annotated[float, Field(ge=0.0)] = 0.0
    truth: TruthSpec = TruthSpec()
    vehicle_radius_m: Annotated[float, Field(gt=0.0)] = 0.25  # closer to a surface: collision
    expect_hover_at_end: bool = False
    scene: list[dict]
    lidar: LidarSpec = LidarSpec()
    app: dict = {}  # overrides of the app's configuration, section by section
    seed: int = 0

    def with_changes(self, **changes) -> Scenario:
        return self.model_copy(update=changes)


class ScenarioError(ValueError):
    pass


def built_in_names() -> list[str]:
    return sorted(p.stem for p in BUILT_IN.glob("*.yaml"))


# What every simulated run gives the app before a scenario's overrides (a loopback link).
SIMULATED_APP_BASE = {
    "px4": {"connection_url": "udpin://127.0.0.1:1", "engage": "auto", "simulation": True}
}


def app_config(scenario: Scenario, base: dict) -> dict:
    """``base`` with the scenario's ``app:`` overrides merged in, section by section."""
    config = {section: dict(values) for section, values in base.items()}
    for section, values in scenario.app.items():
        if isinstance(values, dict):
            config.setdefault(section, {}).update(values)
        else:
            config[section] = values
    return config


def load_scenario(name_or_path: str) -> Scenario:
    path = Path(name_or_path)
    if not path.is_file():
        path = BUILT_IN / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ScenarioError(
            f"no scenario {name_or_path!r}: not a file, and the built-in ones are "
            f"{', '.join(built_in_names())}"
        )
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not YAML: {exc}") from None
    return scenario_from_data(data, path.resolve().parent, str(path))


def scenario_from_data(data: object, base: Path, source: str) -> Scenario:
    """A parsed scenario document checked whole (see the module's docstring); every problem
    is a :class:`ScenarioError` of one line that starts with ``source``."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a mapping, got {type(data).__name__}")
    data = dict(data)
    try:
        if "scene" in data:
            data["scene"] = _resolved_objects(data["scene"], base)
        scenario = Scenario.model_validate(data)
        parse_settings(app_config(scenario, SIMULATED_APP_BASE), "app")
        check_start_clear(scenario, Scene(scenario.scene, base, threads=1))
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()
        )
        raise ScenarioError(f"{source}: {problems}") from None
    except (SceneError, ConfigError, ScenarioError) as exc:
        one_line = " ".join(line.strip() for line in str(exc).splitlines())
        raise ScenarioError(f"{source}: {one_line}") from None
    return scenario


def _resolved_objects(objects: object, base: Path) -> list[dict]:
    """The scene's objects checked, with each mesh file made absolute against ``base`` (the
    scenario's folder), so that every mode and process finds it wherever it runs."""
    parsed = parse_objects(objects)
    resolved = []
    for i, obj in enumerate(parsed):
        if isinstance(obj, Mesh):
            file = obj.path(base)
            if not file.is_file():
                raise SceneError(f"scene object {i} (mesh): file {obj.file!r} not found at {file}")
            obj = obj.model_copy(update={"file": str(file)})
        # The keys the file gave (defaults are not written out): a draw re-read from a
        # campaign.json is then the very draw it was.
        resolved.append(obj.model_dump(mode="json", exclude_unset=True))
    return resolved


def seen_from_start(scenario: Scenario) -> Scenario:
    """The same flight in the frame of its start: origin on the ground below the start, north
    along the start's heading. PX4 SITL always begins at its origin facing north, so a
    scenario whose start is elsewhere (every generated world's) is flown there in this frame:
    the scene, the constant operator's velocity and the wind turned with it; distances, and
    so every verdict, are the same in both frames."""
    north, east = scenario.start.north_east_m
    origin = np.array([north, east, 0.0])
    yaw_rad = float(np.radians(scenario.start.yaw_deg))
    turn = yaw_matrix(-yaw_rad)
    objects = [obj.seen_from(origin, yaw_rad) for obj in parse_objects(scenario.scene)]
    velocity = turn @ np.asarray(scenario.operator.velocity_ned_m_s, dtype=float)
    wind = turn @ np.asarray(scenario.wind_ned_m_s, dtype=float)
    path = tuple(
        tuple(float(v) for v in turn @ (np.asarray(p, dtype=float) - origin))
        for p in scenario.operator.path_ned_m
    )
    return scenario.with_changes(
        scene=[obj.model_dump(mode="json", exclude_unset=True) for obj in objects],
        start=StartSpec(),
        operator=scenario.operator.model_copy(
            update={"velocity_ned_m_s": tuple(float(v) for v in velocity), "path_ned_m": path}
        ),
        wind_ned_m_s=tuple(float(v) for v in wind),
    )


def start_point_ned(scenario: Scenario) -> np.ndarray:
    """Where the scenario's flight begins: above ``start`` at ``altitude_m``."""
    north, east = scenario.start.north_east_m
    return np.array([north, east, -scenario.altitude_m])


def check_start_clear(scenario: Scenario, scene: Scene, clearance_m: float | None = None) -> None:
    """Refuse a start inside an object or closer than ``clearance_m`` (the vehicle's radius
    unless told) to a surface: such a run would measure nothing but its own start."""
    need = scenario.vehicle_radius_m if clearance_m is None else clearance_m
    have = float(scene.clearance(start_point_ned(scenario))[0])
    if have < need:
        where = "inside an object" if have < 0 else f"{have:.2f} m from a surface"
        raise ScenarioError(
            f"start {tuple(round(v, 2) for v in start_point_ned(scenario))} (NED, at "
            f"altitude_m) is {where}; it needs {need:.2f} m of clearance"
        )
