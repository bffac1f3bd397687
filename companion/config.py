"""Loading and validating the YAML configuration into the core's typed parameters.

The schema (key names, types, unknown keys) is checked with pydantic; the physical rules
(p0 < 0, kappa > 0, ...) live in one place, the core dataclasses of ``core/params.py``, and
their errors are reported here under the YAML key they came from. Every error names the file,
the key and the value, and the program refuses to start on any of them.
"""

from __future__ import annotations

import ipaddress
import re
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    ValidationError,
)

from .core.params import CBFParams, ControllerGains, FilterParams, ParameterError

# Every number of the configuration is finite: a NaN static point or a .inf gain is refused.
Num = Annotated[StrictFloat, Field(allow_inf_nan=False)]
Vec3 = tuple[Num, Num, Num]

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent.parent / "config" / "default.yaml"


class ConfigError(ValueError):
    """The configuration cannot be used; the message lists every problem found."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VehicleSection(_Section):
    mass_kg: Num = CBFParams.mass
    gravity_m_s2: Num = CBFParams.g


class CBFSection(_Section):
    """Composite collision CBF. Each default has one home: a value the paper gives is the
    core's (core/params.py: Table II and its vehicle) and is read from there; a value the
    product departs with is set here, once, with its reason (docs/design.md)."""

    # Up to 5 m: beyond it no room or corridor is flyable, and it is surely a typo.
    eps_m: Annotated[Num, Field(gt=0.0, le=5.0)] = CBFParams.eps
    p0: Num = CBFParams.p0
    # The paper's -2 let an adversary climbing at 3 m/s through a canopy seen only at the
    # blind cone's edge (the forest), and only there; -1.5 brakes 0.9 m earlier at 3 m/s.
    p1: Num = -1.5
    alpha1: Num = FilterParams.alpha1
    # Beyond the paper (core/filter.py, "Recovery"): the class-K slope of (16) while h1 < 0,
    # after the map has changed under the vehicle (a wire seen late). null: alpha1, the paper.
    alpha1_recovery: Num | None = 5.0
    # ... on h1's excess below this (<= 0): riding the boundary, h1 dips 0.1-0.6 below zero
    # from the tick's discretisation alone, and the steeper slope there slowed the tunnel.
    recovery_below_h1: Num = -0.5
    gamma: Num = CBFParams.gamma
    # The paper's 20 crept down corridors; with a row per sector 50 still held the vehicle at
    # the tunnel's mouth (README, "Sectors").
    kappa: Num = 100.0
    # Robustness (core/cbf.py): the speed and acceleration at which any obstacle may appear
    # to approach, from estimator drift and model error. 0 and 0: the paper's static chain.
    obstacle_speed_margin_m_s: Num = CBFParams.delta_v
    obstacle_accel_margin_m_s2: Num = CBFParams.delta_a
    # One composite per face of the NED cube around the vehicle, each a row of the QP
    # (core/cbf.py, sector_cbfs): h1's gradient cancelled in a window (README, "Sectors").
    # 1 is the paper's single h1.
    sectors: int = 6


class ThrustBarrierSection(_Section):
    alpha2: Num = FilterParams.alpha2
    eps_T_n: Num = FilterParams.eps_T_n


class FilterSection(_Section):
    weights: tuple[Num, Num, Num, Num] = FilterParams.weights
    rate_limit_rad_s: Vec3 | None = FilterParams.rate_limit_rad_s
    thrust_limits_n: tuple[Num, Num] | None = FilterParams.thrust_limits_n
    constraint_tolerance: Num = FilterParams.constraint_tolerance
    max_qp_iterations: StrictInt = FilterParams.max_qp_iterations
    # Beyond the paper (core/filter.py): the QP also weighs the change from its last answer
    # (README, "The QP"); 0 is the paper's (23).
    smoothing: Num = 4.0
    # Roll/pitch rates the filter may ask (beyond the reference's own) before it gives up the
    # least critical sector's row: in a window and at a hand-over the rows were met only at
    # 18-390 rad/s (README, "Sectors"). null: unlimited, the paper's QP.
    max_rate_rad_s: Num | None = 8.0
    # Simulation only: false sends u_ref unfiltered (the filter still runs and is logged), for
    # the "same runs without the filter" of `companion campaign`. The app refuses it unless
    # the link is a simulator's (a udp URL on the loopback).
    enabled: StrictBool = True


class ControllerSection(_Section):
    K_x: Vec3 = ControllerGains.K_x
    K_v: Vec3 = ControllerGains.K_v
    k_R: Num = ControllerGains.k_R
    k_T: Num = ControllerGains.k_T


class LoopSection(_Section):
    rate_hz: Annotated[Num, Field(gt=0.0, le=1000.0)] = 100.0
    # A late tick (latency and compute over 1.5 periods) still sends the filter's answer; 20
    # in a row is the loop over 0.3 s behind, longer than stall_timeout_s lets it stop. At 5,
    # PX4 SITL on 2 cores went to Hold on bursts of 5-14 ms ticks (OSQP's relaxation, the
    # CPU shared with PX4 and the simulator), and PX4's Hold then drifted with its EKF to
    # 0.29 m of a pole: a Hold is not obstacle-aware, so it is for a loop that is lost.
    max_consecutive_overruns: Annotated[StrictInt, Field(ge=1)] = 20
    stall_timeout_s: Annotated[Num, Field(gt=0.0, le=5.0)] = 0.25  # the watchdog thread's limit
    # odometry: tick on each PX4 sample (a late one is predicted); fixed: a 1/rate_hz grid
    timing: Literal["odometry", "fixed"] = "odometry"
    phase_lock_offset_s: Annotated[Num, Field(ge=0.0, le=0.01)] | None = 0.0003  # fixed only
    # SCHED_FIFO priority of the control thread (needs CAP_SYS_NICE; null: normal scheduling).
    realtime_priority: Annotated[StrictInt, Field(ge=1, le=99)] | None = None


class Px4Section(_Section):
    connection_url: str = "udpin://127.0.0.1:14540"  # PX4 SITL on this machine
    # This is a simulator (PX4 SITL, SIH, HITL, the mock): allows the simulator-only features
    # on a loopback UDP link, and the app checks it against what PX4 reports once connected
    # (app/simulation.py). false: a vehicle, even behind mavlink-router on the loopback.
    simulation: StrictBool = False
    connect_timeout_s: Annotated[Num, Field(gt=0.0)] = 10.0
    odometry_rate_hz: Annotated[Num, Field(gt=0.0, le=500.0)] = 100.0
    # A gap in PX4's odometry shorter than this is flown through on the model's prediction
    # (counted and logged); a longer one is a fault: brake, Hold. PX4's COM_OF_LOSS_T is 1 s.
    odometry_timeout_s: Annotated[Num, Field(gt=0.0, le=1.0)] = 0.3
    # pilot: the vehicle-safe default (the pilot's Offboard switch); config/default.yaml, for
    # PX4 SITL, engages on the operator's request.
    engage: Literal["auto", "operator", "pilot"] = "pilot"
    engage_timeout_s: Annotated[Num, Field(gt=0.0, le=600.0)] = 60.0  # the whole sequence
    engage_confirm_timeout_s: Annotated[Num, Field(gt=0.0, le=30.0)] = 3.0  # one request's
    engage_max_backoff_s: Annotated[Num, Field(gt=0.0, le=60.0)] = 8.0
    takeoff_altitude_m: Annotated[Num, Field(gt=0.0, le=100.0)] = 1.3
    hover_throttle: Annotated[Num, Field(gt=0.0, lt=1.0)] = 0.5
    hover_throttle_from_px4: StrictBool = True  # start from PX4's MPC_THR_HOVER when it has one
    adapt_hover_throttle: StrictBool = True
    # How far the starting hover throttle may be off the vehicle flown (relative): right
    # after the hand-over it is learnt fast, and the barrier allows g times this error,
    # decaying as it is learnt (core/thrust.py). 0.2: mass 0.7-1.4x or a 20% wrong throttle.
    hover_throttle_uncertainty: Annotated[Num, Field(ge=0.0, le=0.5)] = 0.2
    thrust_estimate_time_constant_s: Annotated[Num, Field(gt=0.0)] = 0.05
    # From a setpoint to the body's rates: PX4's rate loop and the motors as one dead time
    # (core/actuation_delay.py); the controller and the filter act on the state that far ahead.
    actuation_lag_s: Annotated[Num, Field(ge=0.0, le=0.5)] = 0.07
    # Of that, the rate loop's first-order lag tau (the dead time is actuation_lag_s - tau/2):
    # the prediction lags the rates from PX4's measured ones. 0: a pure dead time. 0.04: SIH.
    rate_lag_s: Annotated[Num, Field(ge=0.0, le=1.0)] = 0.04


class OperatorSection(_Section):
    """The local operator channel (JSON over UDP): engage requests and velocity commands."""

    bind_address: str = "127.0.0.1"
    port: Annotated[StrictInt, Field(ge=0, le=65535)] = 0  # 0: no operator channel
    # The reference speed of every teleop source. 1.5 m/s is what the filter's gains were
    # tested to hold: a forest campaign at 1.8-2.0 m/s collided in 9 of 50 runs (README).
    max_speed_m_s: Annotated[Num, Field(gt=0.0, le=20.0)] = 1.5
    # Descent apart, as PX4's MPC_Z_VEL_MAX_DN (1 m/s): the campaign's fast draws that still
    # collided all went into the ground while the operator steered down at it.
    max_descent_m_s: Annotated[Num, Field(gt=0.0, le=20.0)] = 1.0
    # The yaw rate of every teleop source (below PX4's MPC_MAN_Y_MAX, 150 deg/s).
    max_yaw_rate_rad_s: Annotated[Num, Field(gt=0.0, le=5.0)] = 2.0
    # Test drills only: lets {"cmd": "inject_stall", "seconds": s} block the loop.
    allow_fault_injection: StrictBool = False


class ObstaclesSection(_Section):
    static_points_ned: list[Vec3] = []
    # The static points are in PX4's frame, so the vehicle is as far from them as its
    # estimate is off: the filter keeps eps plus this many of the EKF's reported position
    # standard deviations (ODOMETRY's covariance, its largest axis) from them. 0: eps alone.
    estimate_sigmas: Annotated[Num, Field(ge=0.0, le=10.0)] = 3.0
    # ... but never more than this beyond eps: an estimate that uncertain (an EKF without GPS)
    # does not know where the static points are, and a barrier inflated to tens of metres
    # would throw the vehicle away from them (the log says so: event=estimate_margin_capped).
    max_estimate_margin_m: Annotated[Num, Field(ge=0.0, le=5.0)] = 1.0


class PerceptionSection(_Section):
    """LiDAR over Zenoh into the voxel map; when enabled it replaces the static obstacles."""

    enabled: StrictBool = False
    zenoh_mode: Literal["peer", "client"] = "peer"
    listen: list[str] = []
    connect: list[str] = []
    zenoh_config_file: str = ""  # Zenoh JSON5: TLS (mutual) and access control; config/zenoh/
    # zenoh-bridge-ros2dds: the ROS 2 topic's name as the key; null: not subscribed.
    key: str | None = "ouster/points"
    # ROS 2 over rmw_zenoh: the fully qualified topic and ROS_DOMAIN_ID, subscribed as
    # <domain>/<topic>/sensor_msgs::msg::dds_::PointCloud2_/<any type hash>; null: not.
    ros2_topic: str | None = None
    ros2_domain: Annotated[StrictInt, Field(ge=0, le=232)] = 0
    sensor_rotation_body: tuple[Vec3, Vec3, Vec3] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )
    sensor_translation_body_m: Vec3 = (0.0, 0.0, 0.0)
    min_range_m: Annotated[Num, Field(ge=0.0)] = 0.3
    max_range_m: Annotated[Num, Field(gt=0.0)] = 50.0
    self_box_min_m: Vec3 = (-0.35, -0.35, -0.3)
    self_box_max_m: Vec3 = (0.35, 0.35, 0.1)
    # A cloud with fewer usable returns than this share of its points is a blind sensor:
    # rejected, and perception goes stale (the vehicle brakes). 0: only a cloud with none.
    min_usable_share: Annotated[Num, Field(ge=0.0, le=0.5)] = 0.01
    voxel_m: Annotated[Num, Field(gt=0.0, le=1.0)] = 0.2
    window_m: Annotated[Num, Field(gt=0.0, le=200.0)] = 20.0
    obstacle_count: Annotated[StrictInt, Field(ge=1, le=100_000)] = 400
    # The filter's set: the nearest point in each direction bin of about this size (world
    # frame, perception/selection.py), at most obstacle_count; null: the obstacle_count nearest.
    direction_bin_deg: Annotated[Num, Field(ge=0.5, le=90.0)] | None = 10.0
    obstacles_per_direction: Annotated[StrictInt, Field(ge=1, le=100)] = 1
    stale_timeout_s: Annotated[Num, Field(gt=0.0)] = 0.5
    cpu_policy: Literal["idle", "batch", "normal"] = "batch"
    # Half the sensor's vertical field of view (OS0: 45). A surface seen at the edge of the
    # blind cones above and below is assumed to continue across them; null turns that off.
    blind_cone_half_fov_deg: Annotated[Num, Field(gt=0.0, lt=90.0)] | None = 45.0


class AxisSection(_Section):
    code: str  # evdev axis name, e.g. ABS_RY
    sign: Literal[1.0, -1.0] = 1.0


class JoystickSection(_Section):
    """Mode 2: right stick horizontal velocity, left stick climb rate and yaw rate."""

    device: str = ""  # /dev/input/eventN, or part of the device's name
    forward: AxisSection = AxisSection(code="ABS_RY", sign=-1.0)
    right: AxisSection = AxisSection(code="ABS_RX", sign=1.0)
    climb: AxisSection = AxisSection(code="ABS_Y", sign=-1.0)
    yaw: AxisSection = AxisSection(code="ABS_X", sign=1.0)
    deadband: Annotated[Num, Field(ge=0.0, lt=1.0)] = 0.08
    expo: Annotated[Num, Field(ge=0.0, le=1.0)] = 0.3
    max_horizontal_m_s: Annotated[Num, Field(gt=0.0, le=20.0)] = 2.0
    max_climb_m_s: Annotated[Num, Field(gt=0.0, le=5.0)] = 1.0
    max_yaw_rate_rad_s: Annotated[Num, Field(gt=0.0, le=5.0)] = 1.0
    deadman_button: str | None = "BTN_TR"
    engage_button: str | None = None


class TeleopZenohSection(_Section):
    mode: Literal["peer", "client"] = "peer"
    listen: list[str] = []
    connect: list[str] = []
    # The ground station's key. Teleop on any other key under its parent
    # (companion/teleop/**) is ignored and counted.
    key: str = "companion/teleop/ground"
    config_file: str = ""  # Zenoh JSON5: TLS (mutual) and access control; config/zenoh/


class TeleopSection(_Section):
    """Where velocity commands come from, how they are smoothed, when they stop counting."""

    source: Literal["operator", "zenoh", "joystick"] = "operator"
    timeout_s: Annotated[Num, Field(gt=0.0, le=5.0)] = 0.5
    max_accel_m_s2: Annotated[Num, Field(gt=0.0, le=20.0)] = 2.0
    max_jerk_m_s3: Annotated[Num, Field(gt=0.0, le=200.0)] = 6.0
    zenoh: TeleopZenohSection = TeleopZenohSection()
    joystick: JoystickSection = JoystickSection()


class FlightLogSection(_Section):
    """The MCAP flight log (odometry, references, u_ref/u_safe, CBF values, obstacles, events)."""

    directory: str = ""  # "" : no log
    obstacle_rate_hz: Annotated[Num, Field(gt=0.0, le=100.0)] = 2.0
    max_file_mb: Annotated[Num, Field(ge=1.0)] = 512.0  # then the next file (-001.mcap, ...)
    min_free_mb: Annotated[Num, Field(ge=0.0)] = 500.0  # below this logging stops, and says so


class FoxgloveLiveSection(_Section):
    """The flight log's channels served live over Foxglove's WebSocket protocol
    (``flightlog/foxglove_live.py``): subscribe only, never a way to command the vehicle."""

    enabled: bool = False
    # The loopback unless told: whoever can connect sees the flight (an SSH tunnel reaches it).
    host: str = "127.0.0.1"
    port: Annotated[StrictInt, Field(ge=0, le=65535)] = 8765  # Foxglove's default; 0: any free


class Settings(_Section):
    vehicle: VehicleSection = VehicleSection()
    cbf: CBFSection = CBFSection()
    thrust_barrier: ThrustBarrierSection = ThrustBarrierSection()
    filter: FilterSection = FilterSection()
    controller: ControllerSection = ControllerSection()
    loop: LoopSection = LoopSection()
    px4: Px4Section = Px4Section()
    operator: OperatorSection = OperatorSection()
    obstacles: ObstaclesSection = ObstaclesSection()
    perception: PerceptionSection = PerceptionSection()
    teleop: TeleopSection = TeleopSection()
    flight_log: FlightLogSection = FlightLogSection()
    foxglove_live: FoxgloveLiveSection = FoxgloveLiveSection()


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
    errors += _vehicle_link_errors(s)
    errors += _perception_errors(s.perception)
    errors += _endpoint_errors(s)
    errors += _bind_address_errors(s.operator.bind_address)
    errors += _zenoh_file_errors(
        [
            ("perception.zenoh_config_file", s.perception.zenoh_config_file),
            ("teleop.zenoh.config_file", s.teleop.zenoh.config_file),
        ]
    )
    if "/" not in s.teleop.zenoh.key.strip("/") or "*" in s.teleop.zenoh.key:
        errors.append(
            f"teleop.zenoh.key {s.teleop.zenoh.key!r}: give the ground station's own key "
            "(e.g. companion/teleop/ground): no wildcards, and a parent under which any "
            "other key is ignored and counted"
        )
    if s.px4.rate_lag_s > 2.0 * s.px4.actuation_lag_s:
        errors.append(
            f"px4.rate_lag_s = {s.px4.rate_lag_s!r}: must be <= 2 x px4.actuation_lag_s "
            f"({2.0 * s.px4.actuation_lag_s:g} s): the dead time is actuation_lag_s - "
            "rate_lag_s / 2 (companion actuation-lag ULOG measures both)"
        )
    if errors or cbf is None or filt is None or gains is None:
        raise ConfigError("\n".join(errors))
    return CoreParams(settings=settings, cbf=cbf, filter=filt, controller=gains)


def _vehicle_link_errors(s: Settings) -> list[str]:
    """What only a simulator may do. A simulator is ``px4.simulation: true`` on a UDP link on
    the loopback (and PX4 must agree once connected: app/simulation.py); anything else is a
    vehicle, where nothing arms by itself, no network message alone engages or steers
    (engaging takes the joystick's engage button or the pilot's Offboard switch), and the
    filter always filters."""
    url = s.px4.connection_url
    if s.px4.simulation and not _is_loopback_udp(url):
        return [
            f"px4.simulation = True: a simulator is reached over UDP on the loopback "
            f"(px4.connection_url is {url!r})"
        ]
    if is_simulator(s):
        return []
    where = (
        "only allowed with px4.simulation: true against a simulator on the loopback "
        f"(px4.connection_url is {url!r})"
    )
    errors = []
    if s.operator.port and s.teleop.source == "operator":
        errors.append(
            "teleop.source = operator with operator.port set: the UDP operator channel has no "
            "authentication and must not steer a vehicle (it answers status only there); "
            "use teleop.source joystick or zenoh (with TLS)"
        )
    if not s.filter.enabled:
        errors.append(f"filter.enabled = False: {where}")
    if s.px4.engage == "auto":
        errors.append(f"px4.engage = auto arms and takes off by itself: {where}")
    if s.operator.allow_fault_injection:
        errors.append(f"operator.allow_fault_injection = True: {where}")
    if s.px4.engage == "operator" and not (
        s.teleop.source == "joystick" and s.teleop.joystick.engage_button
    ):
        errors.append(
            "px4.engage = operator on a vehicle needs the joystick's engage button "
            "(teleop.source: joystick and teleop.joystick.engage_button), since an engage "
            "request over the network is refused there; or use px4.engage: pilot"
        )
    return errors


def _perception_errors(pc: PerceptionSection) -> list[str]:
    """What the schema's types cannot say of the perception section."""
    errors = []
    R = np.array(pc.sensor_rotation_body, dtype=float)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0.0:
        errors.append(
            f"perception.sensor_rotation_body = {R.tolist()}: not a rotation (it must be "
            "orthonormal with determinant +1; a scaled matrix or a reflection would misplace "
            "every obstacle)"
        )
    if pc.min_range_m >= pc.max_range_m:
        errors.append(
            f"perception.min_range_m = {pc.min_range_m!r}: must be < perception.max_range_m "
            f"({pc.max_range_m!r}): no return would be kept"
        )
    for axis, (low, high) in enumerate(zip(pc.self_box_min_m, pc.self_box_max_m, strict=True)):
        if low >= high:
            errors.append(
                f"perception.self_box_min_m[{axis}] = {low!r}: must be < "
                f"perception.self_box_max_m[{axis}] ({high!r})"
            )
    if pc.key is not None:
        errors += _key_errors("perception.key", pc.key)
    if pc.ros2_topic is not None and not _ROS2_TOPIC.match(pc.ros2_topic):
        errors.append(
            f"perception.ros2_topic = {pc.ros2_topic!r}: give a fully qualified ROS 2 topic "
            "name (e.g. /ouster/points: '/'-separated tokens of letters, digits and '_', "
            "none starting with a digit)"
        )
    if pc.enabled and pc.key is None and pc.ros2_topic is None:
        errors.append(
            "perception.key and perception.ros2_topic are both null: perception would "
            "subscribe to nothing (give the bridge's key, the rmw_zenoh topic, or both)"
        )
    return errors


# A fully qualified ROS 2 topic name (design article 140): /token[/token...].
_ROS2_TOPIC = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


def _key_errors(name: str, key: str) -> list[str]:
    """A Zenoh key the app subscribes to: one concrete key, no wildcard (``*``, ``**``,
    ``$*``) that would take any publisher's data as the LiDAR's."""
    if not key or "*" in key or "$" in key:
        return [f"{name} = {key!r}: give one concrete key (e.g. ouster/points), no wildcards"]
    try:
        import zenoh

        zenoh.KeyExpr(key)
    except Exception as exc:  # zenoh's own parser says what is wrong
        return [f"{name} = {key!r}: not a Zenoh key: {exc}"]
    return []


# Zenoh's locators: <protocol>/<address>; for the IP protocols <host>:<port>.
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_OTHER_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")
_HOST_PORT = re.compile(r"^(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9.-]+):(\d{1,5})$")


def _endpoint_errors(s: Settings) -> list[str]:
    errors = []
    for name, endpoints in (
        ("perception.listen", s.perception.listen),
        ("perception.connect", s.perception.connect),
        ("teleop.zenoh.listen", s.teleop.zenoh.listen),
        ("teleop.zenoh.connect", s.teleop.zenoh.connect),
    ):
        for i, endpoint in enumerate(endpoints):
            why = _endpoint_problem(endpoint, listening=name.endswith("listen"))
            if why:
                errors.append(f"{name}[{i}] = {endpoint!r}: {why}")
    return errors


def _endpoint_problem(endpoint: str, listening: bool) -> str | None:
    locator = endpoint.split("#", 1)[0]  # "#..." carries Zenoh's own options
    protocol, slash, address = locator.partition("/")
    if not slash or not address:
        return "a Zenoh endpoint is <protocol>/<address>, e.g. tcp/192.168.1.10:7447"
    if protocol in _OTHER_PROTOCOLS:
        return None
    if protocol not in _IP_PROTOCOLS:
        known = ", ".join(_IP_PROTOCOLS + _OTHER_PROTOCOLS)
        return f"unknown protocol {protocol!r} (one of {known})"
    match = _HOST_PORT.match(address)
    if match is None:
        return "the address must be <host>:<port> (an IPv6 host in brackets)"
    port = int(match.group(2))
    if not (0 if listening else 1) <= port <= 65535:
        return f"port {port} is not a port"
    return None


def _bind_address_errors(address: str) -> list[str]:
    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        return [f"operator.bind_address = {address!r}: not an IP address (e.g. 127.0.0.1)"]
    if not ip.is_loopback:
        return [
            f"operator.bind_address = {address!r}: the operator channel has no authentication: "
            "it is bound to the loopback only (127.0.0.1 or ::1)"
        ]
    return []


def _zenoh_file_errors(files: list[tuple[str, str]]) -> list[str]:
    errors = []
    for key, path in files:
        if not path:
            continue
        if not Path(path).is_file():
            errors.append(f"{key}: no such file {path!r}")
            continue
        try:
            import zenoh

            zenoh.Config.from_file(path)
        except Exception as exc:  # zenoh's own parser says what is wrong
            errors.append(f"{key}: {path} is not a valid Zenoh configuration: {exc}")
    return errors


def is_simulator(s: Settings) -> bool:
    """The config says simulator, over a link a simulator can be on (PX4 must agree too)."""
    return s.px4.simulation and _is_loopback_udp(s.px4.connection_url)


def _is_loopback_udp(url: str) -> bool:
    return url.startswith(("udpin://127.0.0.1:", "udp://127.0.0.1:", "udpout://127.0.0.1:"))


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
