"""The configuration's schema: one pydantic section per YAML section, unknown keys refused.

Each default has one home. A value the paper gives is read from the core's dataclasses
(core/params.py: Table II and its vehicle); a value the product departs with is set here,
once, with its reason; config/default.yaml is checked against this (tests/test_defaults.py).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt

from ..core.params import CBFParams, ControllerGains, FilterParams

# Every number of the configuration is finite: a NaN static point or a .inf gain is refused.
Num = Annotated[StrictFloat, Field(allow_inf_nan=False)]
Vec3 = tuple[Num, Num, Num]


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
    # The chain's poles (P0, P1, alpha1) = (4, 3, 3), not the paper's (3, 2, 1): a straight
    # pass is left alone beyond c_pass(v) = sqrt(eps^2 + v^2 sum 1/P^2), 1.94 m at 1.5 m/s
    # with (3, 1.5, 1) and 0.94 m with these, so a pilot 1 m from a wall is not braked for it
    # (docs/design.md, "How close a pilot may pass"). Faster poles hold the boundary tighter:
    # what the model gets wrong then shows in full, which the measured delta_a pays for
    # (model_error_window_s; docs/design.md, "One robust barrier").
    p0: Num = -4.0
    p1: Num = -3.0
    alpha1: Num = 3.0
    # Beyond the paper (core/filter.py, "Recovery"): the class-K slope of (16) while h1 < 0,
    # after the map has changed under the vehicle (a wire seen late). null: alpha1, the paper.
    alpha1_recovery: Num | None = 5.0
    # ... on h1's excess below this (<= 0): riding the boundary, h1 dips 0.1-0.6 below zero
    # from the tick's discretisation alone, and the steeper slope there slowed the tunnel.
    recovery_below_h1: Num = -0.5
    gamma: Num = CBFParams.gamma
    # The paper's 20 crept down corridors; with a row per sector 50 still held the vehicle at
    # the tunnel's mouth (docs/design.md, "Sectors").
    kappa: Num = 100.0
    # Robustness (core/cbf.py): the speed and acceleration at which any obstacle may appear
    # to approach, from estimator drift and model error. 0 and 0: the paper's static chain.
    obstacle_speed_margin_m_s: Num = CBFParams.delta_v
    obstacle_accel_margin_m_s2: Num = CBFParams.delta_a
    # The model's acceleration error measured in flight over this window (core/model_error.py)
    # is the robust chain's delta_a (docs/design.md, "One robust barrier"); null: not measured.
    model_error_window_s: Annotated[Num, Field(ge=0.1, le=5.0)] | None = 0.5
    # ... its peak held, decaying with this time constant
    model_error_hold_s: Annotated[Num, Field(gt=0.0, le=30.0)] = 1.0
    # One composite per face of the NED cube around the vehicle, each a row of the QP
    # (core/cbf.py, sector_cbfs): h1's gradient cancelled in a window (docs/design.md, "Sectors").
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
    # (docs/design.md, "The QP"); 0 is the paper's (23).
    smoothing: Num = 4.0
    # Roll/pitch rates the filter may ask (beyond the reference's own) before it gives up the
    # least critical sector's row: in a window and at a hand-over the rows were met only at
    # 18-390 rad/s (docs/design.md, "Sectors"). null: unlimited, the paper's QP.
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
    # The QP's body-rate bounds from PX4's MC_ROLLRATE_MAX, MC_PITCHRATE_MAX, MC_YAWRATE_MAX
    # unless filter.rate_limit_rad_s sets them (app/input_bounds.py; docs/design.md, "Input
    # bounds that keep feasibility").
    rate_limits_from_px4: StrictBool = True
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
    # The velocity flown on is PX4's plus the difference between its position's rate and
    # its velocity, low-passed with this time constant (core/velocity_estimate.py); null:
    # PX4's velocity as it is. 0.3: measured on PX4 SITL on both profiles (docs/px4.md).
    velocity_consistency_time_constant_s: Annotated[Num, Field(gt=0.0, le=10.0)] | None = 0.3


class OperatorSection(_Section):
    """The local operator channel (JSON over UDP): engage requests and velocity commands."""

    bind_address: str = "127.0.0.1"
    port: Annotated[StrictInt, Field(ge=0, le=65535)] = 0  # 0: no operator channel
    # The reference speed of every teleop source. 1.5 m/s is what the filter's gains were
    # tested to hold: a forest campaign at 1.8-2.0 m/s collided in 9 of 50 runs (docs/limits.md).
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


class _RosTopicOverZenoh(_Section):
    """A ROS 2 topic subscribed over Zenoh: the session, and the topic in either key style."""

    enabled: StrictBool = False
    zenoh_mode: Literal["peer", "client"] = "peer"
    listen: list[str] = []
    connect: list[str] = []
    zenoh_config_file: str = ""  # Zenoh JSON5: TLS (mutual) and access control; config/zenoh/
    # zenoh-bridge-ros2dds: the ROS 2 topic's name as the key; null: not subscribed.
    key: str | None = None
    # ROS 2 over rmw_zenoh: the fully qualified topic and ROS_DOMAIN_ID, subscribed as
    # <domain>/<topic>/<the message's DDS type>/<any type hash>; null: not.
    ros2_topic: str | None = None
    ros2_domain: Annotated[StrictInt, Field(ge=0, le=232)] = 0


class PerceptionSection(_RosTopicOverZenoh):
    """LiDAR over Zenoh into the voxel map; when enabled it replaces the static obstacles."""

    key: str | None = "ouster/points"  # a sensor_msgs/PointCloud2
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


class ExternalOdometrySection(_RosTopicOverZenoh):
    """The vehicle's own LiDAR-inertial or visual odometry (ROS 2 nav_msgs/Odometry over
    Zenoh), handed to PX4's EKF2 as MAVLink ODOMETRY; docs/px4.md, "Flying without GPS"."""

    key: str | None = "odometry"  # a nav_msgs/Odometry
    # The odometry's body axes (FRD, after ROS's FLU) to PX4's body axes, and the odometry's
    # body origin in PX4's body (FRD, m): the sensor's mounting (odometry/frames.py).
    body_rotation: tuple[Vec3, Vec3, Vec3] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    body_translation_m: Vec3 = (0.0, 0.0, 0.0)
    # false: the source's twist is not sent (FAST-LIO leaves it zero); PX4 fuses the pose only.
    use_twist: StrictBool = True
    # Carried to PX4 when the source's covariance is all zeros (ROS: unknown); the log says so.
    position_std_m: Annotated[Num, Field(gt=0.0, le=10.0)] = 0.02
    rotation_std_rad: Annotated[Num, Field(gt=0.0, le=1.0)] = 0.01
    velocity_std_m_s: Annotated[Num, Field(gt=0.0, le=10.0)] = 0.05
    rate_std_rad_s: Annotated[Num, Field(gt=0.0, le=10.0)] = 0.05
    # A position this far from the last one carried on is refused (odometry/gate.py) ...
    max_jump_m: Annotated[Num, Field(gt=0.0, le=100.0)] = 1.0
    # ... and one beyond this is the source's relocalisation: passed on as a reset.
    reset_jump_m: Annotated[Num, Field(gt=0.0, le=100.0)] = 0.1
    quaternion_tolerance: Annotated[Num, Field(gt=0.0, le=0.1)] = 1e-3
    lost_after_s: Annotated[Num, Field(gt=0.0, le=10.0)] = 0.2
    # The EKF origin the app sets once the odometry flows (SET_GPS_GLOBAL_ORIGIN), always at
    # altitude 0: at a real altitude a gap in the odometry resets the EKF's height by it.
    origin_latitude_deg: Annotated[Num, Field(ge=-90.0, le=90.0)] = 47.397742
    origin_longitude_deg: Annotated[Num, Field(ge=-180.0, le=180.0)] = 8.545594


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
    external_odometry: ExternalOdometrySection = ExternalOdometrySection()
    teleop: TeleopSection = TeleopSection()
    flight_log: FlightLogSection = FlightLogSection()
    foxglove_live: FoxgloveLiveSection = FoxgloveLiveSection()
