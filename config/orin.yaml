# The vehicle: NVIDIA Orin (JetPack 6) with PX4 on TELEM2 and an Ouster OS0-64 whose driver
# publishes PointCloud2 over Zenoh (zenoh-bridge-ros2dds, or ouster-ros with rmw_zenoh).
# Everything not set here is config/default.yaml's (the paper's Table II gains among them).
# Check it before a flight:  companion check-config /etc/companion/orin.yaml
#
# On a vehicle link the app never arms and never engages by itself: px4.engage is the pilot's
# Offboard switch (or the joystick's engage button, with engage: operator); config.py refuses
# auto engage, the filter bypass and fault drills here.

loop:
  rate_hz: 100.0
  realtime_priority: 50           # SCHED_FIFO (the unit grants CAP_SYS_NICE and LimitRTPRIO)

px4:
  connection_url: "serial:///dev/ttyTHS1:921600"   # TELEM2 on the Orin's UART (PX4: MAV_1_*)
  simulation: false               # a vehicle: no simulator-only feature (config.py)
  engage: pilot                   # the pilot switches to Offboard on the RC; the app then flies
  hover_throttle: 0.5             # the vehicle's measured hover throttle (MPC_THR_HOVER)

operator:
  port: 0                         # no UDP operator channel on the vehicle

perception:
  enabled: true
  zenoh_mode: peer
  listen: ["tls/127.0.0.1:7460"]  # the LiDAR driver's bridge on this computer
  connect: []
  key: ouster/points
  # mutual TLS, and only the certificate named lidar-bridge may publish clouds
  zenoh_config_file: /etc/companion/zenoh/vehicle-perception.json5
  # The OS0 mounted upright, 12 cm above the body origin (FRD: z down), connector aft.
  sensor_rotation_body: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
  sensor_translation_body_m: [0.0, 0.0, -0.12]
  self_box_min_m: [-0.35, -0.35, -0.25]
  self_box_max_m: [0.35, 0.35, 0.15]

external_odometry:                # the LiDAR-inertial odometry (FAST-LIO2 on the Orin) to EKF2;
  enabled: true                   # PX4 set up with config/px4/external_odometry.params
  zenoh_mode: peer
  listen: ["tls/127.0.0.1:7461"]  # the odometry node's bridge on this computer
  key: Odometry                   # FAST-LIO2's topic /Odometry through zenoh-bridge-ros2dds
  zenoh_config_file: /etc/companion/zenoh/vehicle-perception.json5
  use_twist: false                # FAST-LIO2 leaves its twist zero: PX4 fuses the pose only
  # The OS0-64's IMU frame (FAST-LIO2's body) in PX4's body: measure the lever arm.
  body_translation_m: [0.0, 0.0, -0.1]

teleop:
  source: joystick                # the pilot's gamepad on this computer (USB or Bluetooth)
  timeout_s: 0.5
  zenoh:                          # with source: zenoh, the ground station's stick instead
    listen: ["tls/0.0.0.0:7448"]
    key: companion/teleop/ground
    # mutual TLS, and only the certificate named ground-station may publish teleop
    config_file: /etc/companion/zenoh/vehicle-teleop.json5
  joystick:
    device: "Xbox Wireless Controller"   # part of the name, or /dev/input/by-id/...
    deadman_button: BTN_TR
    engage_button: null           # engage: pilot; set e.g. BTN_START with engage: operator

flight_log:
  directory: /var/log/companion/flights   # the unit's LogsDirectory
  max_file_mb: 512
  min_free_mb: 1000
