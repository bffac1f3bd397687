# The configuration for PX4 SITL on this machine, every setting shown with the schema's
# default (companion/config/schema.py; the paper's Table II values come from core/params.py)
# except two set for SITL: px4.engage and px4.simulation (tests/test_defaults.py checks it).
# The vehicle's: config/orin.yaml.
# SI units everywhere (m, s, rad, N, kg). Every key is checked at start-up:
# `companion check-config FILE` explains any error.

vehicle:
  mass_kg: 2.58          # take-off mass of the paper's quadrotor
  gravity_m_s2: 9.81

cbf:                     # composite collision CBF h1, eqs. (13)-(16)
  eps_m: 0.5             # safety radius around every obstacle point (epsilon)
  p0: -4.0               # poles of the exponential CBF chain (14), must be < 0; with alpha1
  p1: -3.0               # a pass is left alone from c_pass = 0.94 m at 1.5 m/s, 1.68 m at 3
  alpha1: 3.0            # (docs/design.md, "How close a pilot may pass"); class-K gain of (16)
  alpha1_recovery: 5.0   # its slope while h1 < 0, after the map changed under the vehicle
                         # (docs/design.md, "Recovery"); null: alpha1, the paper's
  recovery_below_h1: -0.5  # ... on the part of h1 below this (<= 0)
  gamma: 40.0            # tanh saturation of (15)
  kappa: 100.0           # softmin sharpness of (15); the paper's 20 creeps in corridors
                         # (docs/design.md, "One kappa" and "Sectors")
  # Beyond the paper (docs/design.md, "Obstacles that appear to move"): every obstacle taken as
  # approaching at this speed and acceleration (estimate drift, model error). 0: static.
  # 0 on external odometry (EKF2 within centimetres); 0.3 on PX4's GPS profile, whose EKF
  # drifts 0.3-0.5 m/s from the truth (docs/px4.md, "Two profiles").
  obstacle_speed_margin_m_s: 0.0
  obstacle_accel_margin_m_s2: 0.0
  # ... and at the model's acceleration error measured in flight over this window, its peak
  # held with model_error_hold_s (core/model_error.py; docs/design.md, "One robust barrier");
  # null: not measured
  model_error_window_s: 0.5
  model_error_hold_s: 1.0
  sectors: 6             # one composite per face of the cube around the vehicle, each a row
                         # of the QP (docs/design.md, "Sectors"); 1: the paper's single h1

thrust_barrier:          # h2 = T - eps_T, eqs. (18)-(19)
  alpha2: 5.0
  eps_T_n: 7.5

filter:                  # the QP (23)
  # Diagonal of P for u = [roll rate, pitch rate, yaw rate (rad/s), thrust rate (N/s)]:
  # 1 rad/s of body rate costs as much as 20 N/s of thrust rate.
  weights: [1.0, 1.0, 1.0, 0.0025]
  rate_limit_rad_s: null          # e.g. [3.5, 3.5, 2.0]; beyond the paper, relaxed first
  thrust_limits_n: null           # e.g. [2.0, 50.0] on the next commanded thrust
  constraint_tolerance: 1.0e-6    # the answer meets every kept constraint to this margin
  max_qp_iterations: 1000        # per OSQP solve; a stopped solve is repaired or its least
                                  # critical row given up (docs/design.md, "The QP")
  # Beyond the paper: when the filter acts, the QP also weighs the change from its last
  # answer, smoothing * (u - u_prev)^T P (u - u_prev) (docs/design.md, "The QP"). 0: the paper's (23).
  smoothing: 4.0
  # Roll/pitch rate the filter may ask beyond the reference's own before it gives up the
  # least critical sector (docs/design.md, "Sectors"); null: unlimited (the paper's QP).
  max_rate_rad_s: 8.0
  enabled: true                   # false (simulation on the loopback only): u_ref unfiltered

controller:              # geometric reference controller (10a)-(10c)
  K_x: [7.0, 7.0, 10.0]  # N/m per NED axis
  K_v: [7.5, 7.5, 9.0]   # N s/m per NED axis
  k_R: 6.0               # 1/s
  k_T: 15.0              # 1/s

loop:
  rate_hz: 100.0
  max_consecutive_overruns: 20    # this many late ticks in a row (0.3 s behind): Hold
  stall_timeout_s: 0.25           # the watchdog thread commands Hold if no tick ends for this long
  timing: odometry                # tick on each PX4 odometry sample, on PX4's own schedule (a
                                  # sample later than 1.5/rate_hz: tick on the prediction);
                                  # fixed: a drift-free 1/rate_hz grid
  phase_lock_offset_s: 0.0003     # fixed only: ticks fall this long after odometry arrives
  realtime_priority: null         # SCHED_FIFO for every app thread (needs CAP_SYS_NICE)

px4:
  connection_url: "udpin://127.0.0.1:14540" # PX4 SITL on this machine; the Orin: config/orin.yaml
  simulation: true                # a simulator (PX4 SITL): checked against what PX4 reports; the
                                  # code's default, false, is a vehicle (config/orin.yaml)
  connect_timeout_s: 10.0
  odometry_rate_hz: 100.0
  odometry_timeout_s: 0.3         # a longer odometry gap is a fault (Hold); shorter ones are
                                  # flown through on model (9)'s prediction, counted and logged
  engage: operator                # auto (simulation only) | operator | pilot (the code's default)
  engage_timeout_s: 60.0          # arm, take off and Offboard must be done by then: engage_failed
  engage_confirm_timeout_s: 3.0   # a request's effect must show in PX4's reports by then, or
  engage_max_backoff_s: 8.0       # it is sent again, after a backoff doubling up to this
  takeoff_altitude_m: 1.3         # auto engage: PX4 takes off, the app climbs the rest in Offboard
  hover_throttle: 0.5             # PX4 normalised thrust that holds the vehicle's weight
  hover_throttle_from_px4: true   # start from PX4's MPC_THR_HOVER instead, when PX4 gives it
  rate_limits_from_px4: true      # the QP's rate bounds from PX4's MC_*RATE_MAX (unless
                                  # filter.rate_limit_rad_s gives them; docs/design.md, "Input bounds")
  adapt_hover_throttle: true      # refine it online from the measured vertical acceleration
  hover_throttle_uncertainty: 0.2 # how far that start may be off (relative): learnt fast after
                                  # the hand-over, the barrier allowing g x this, decaying
  thrust_estimate_time_constant_s: 0.05   # T_est: low-pass of the thrust commands (Sec. V-B)
  actuation_lag_s: 0.07           # setpoint to body rates (PX4's rate loop, the motors) as one
                                  # dead time: decide on the state it will act on (0: the
                                  # paper's model). 0.07: PX4 SITL's SIH, measured. A vehicle
                                  # with a faster rate loop must set its own, smaller value:
                                  # `companion actuation-lag ULOG` (docs/px4.md, "Actuation lag")
  rate_lag_s: 0.04                # of that, the rate loop's first-order lag (dead time =
                                  # actuation_lag_s - rate_lag_s / 2): the prediction lags
                                  # the body's rates from PX4's measured ones. 0.04: SIH.
  velocity_consistency_time_constant_s: 0.3  # fly on PX4's velocity corrected toward the
                                  # rate of its own position, low-passed this long (null:
                                  # PX4's velocity as is); docs/px4.md, "Holding position"

operator:                         # local JSON-over-UDP channel: engage, velocity commands
  bind_address: 127.0.0.1
  port: 0                         # 0: disabled
  max_speed_m_s: 1.5              # any teleop source: the filter's tested envelope (docs/limits.md)
  max_descent_m_s: 1.0            # descending apart, as PX4's MPC_Z_VEL_MAX_DN
  max_yaw_rate_rad_s: 2.0         # every teleop source's yaw rate (PX4's MPC_MAN_Y_MAX: 150 deg/s)
  allow_fault_injection: false    # drills only: {"cmd": "inject_stall"} freezes the loop

obstacles:
  static_points_ned: []           # [[north, east, down], ...] until the LiDAR map feeds the filter
  estimate_sigmas: 3.0            # kept eps + this many of the EKF's position sd from them
  max_estimate_margin_m: 1.0      # ... at most eps + this (an EKF that uncertain: logged)

perception:                       # Ouster PointCloud2 (CDR) over Zenoh -> voxel map -> filter
  enabled: false                  # true: the LiDAR map replaces obstacles.static_points_ned
  zenoh_mode: peer                # or client (to a router)
  listen: []                      # e.g. ["tcp/0.0.0.0:7447"]
  connect: []                     # e.g. ["tcp/192.168.1.10:7447"]
  key: ouster/points              # zenoh-bridge-ros2dds: the topic's name (null: not used)
  ros2_topic: null                # rmw_zenoh: e.g. /ouster/points, subscribed as
  ros2_domain: 0                  #   <domain>/<topic>/sensor_msgs::msg::dds_::PointCloud2_/*
  zenoh_config_file: ""           # Zenoh JSON5 with TLS and access control (config/zenoh/)
  sensor_rotation_body: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # sensor -> FRD
  sensor_translation_body_m: [0.0, 0.0, 0.0]
  min_range_m: 0.3
  max_range_m: 50.0
  self_box_min_m: [-0.35, -0.35, -0.3]   # returns inside this sensor-frame box: the airframe
  self_box_max_m: [0.35, 0.35, 0.1]
  min_usable_share: 0.01          # fewer usable returns than this: a blind sensor (brake)
  voxel_m: 0.2
  window_m: 20.0
  obstacle_count: 400             # at most this many map points feed the filter:
  direction_bin_deg: 10.0         # the nearest in each direction bin of about this size
  obstacles_per_direction: 1      # (perception/selection.py); null bins: the N nearest
  stale_timeout_s: 0.5            # no valid cloud for this long: brake to a hover and hold
  cpu_policy: batch               # batch: SCHED_BATCH at nice 5, a share of a busy machine but
                                  # behind the loop; idle: only CPU nothing else wants (any
                                  # busy process starves the map: it goes stale and the vehicle
                                  # brakes); normal
  blind_cone_half_fov_deg: 45.0   # half the vertical FOV: surfaces seen at the edge of the blind
                                  # cones above/below are assumed to continue across them

external_odometry:                # the vehicle's LIO/VIO (nav_msgs/Odometry over Zenoh) to EKF2
  enabled: false                  # docs/px4.md, "Flying without GPS"; PX4 set up with
                                  # config/px4/external_odometry.params (checked at connect)
  zenoh_mode: peer
  listen: []
  connect: []
  zenoh_config_file: ""
  key: odometry                   # zenoh-bridge-ros2dds: the topic's name
  ros2_topic: null                # rmw_zenoh: the fully qualified topic (+ ros2_domain)
  ros2_domain: 0
  body_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # odometry body -> PX4's
  body_translation_m: [0.0, 0.0, 0.0]  # the odometry's body origin in PX4's body (FRD)
  use_twist: true                 # false for a source that leaves its twist zero (FAST-LIO)
  position_std_m: 0.02            # carried when the source sends no covariance (logged)
  rotation_std_rad: 0.01
  velocity_std_m_s: 0.05
  rate_std_rad_s: 0.05
  max_jump_m: 1.0                 # farther from the pose carried on: refused
  reset_jump_m: 0.1               # farther: the source's relocalisation, passed on as a reset
  quaternion_tolerance: 0.001
  lost_after_s: 0.2
  origin_latitude_deg: 47.397742  # the EKF origin the app sets, always at altitude 0
  origin_longitude_deg: 8.545594

teleop:                           # the operator's velocity commands
  source: operator                # operator (the local UDP channel) | zenoh | joystick
  timeout_s: 0.5                  # no command for this long: hover (the log says why)
  max_accel_m_s2: 2.0             # the reference follows a stick step with these limits
  max_jerk_m_s3: 6.0
  zenoh:                          # source zenoh: JSON messages from the ground station
    mode: peer
    listen: []
    connect: []
    key: companion/teleop/ground  # the ground station's; other keys under companion/teleop: ignored, counted
    config_file: ""               # Zenoh JSON5 with TLS and access control (config/zenoh/)
  joystick:                       # source joystick: evdev, mode 2
    device: ""                    # /dev/input/eventN, or part of the device's name
    forward: {code: ABS_RY, sign: -1.0}
    right: {code: ABS_RX, sign: 1.0}
    climb: {code: ABS_Y, sign: -1.0}
    yaw: {code: ABS_X, sign: 1.0}
    deadband: 0.08
    expo: 0.3
    max_horizontal_m_s: 2.0
    max_climb_m_s: 1.0
    max_yaw_rate_rad_s: 1.0
    deadman_button: BTN_TR        # held to fly; released: hover. null: no dead-man
    engage_button: null           # e.g. BTN_START: engage Offboard (engage: operator)

flight_log:
  directory: ""                   # MCAP flight logs go here ("" : none)
  obstacle_rate_hz: 2.0
  max_file_mb: 512                # a file this big is finished and the next one begun
  min_free_mb: 500                # below this much free disk, logging stops (and says so)

foxglove_live:                    # the flight log's channels live in Foxglove (subscribe only)
  enabled: false
  host: 127.0.0.1                 # the loopback unless told (whoever connects sees the flight)
  port: 8765                      # Foxglove's default; 0: any free port (the journal says which)
