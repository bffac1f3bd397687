# Experiment B of the paper: a forest (trunks, foliage, a canopy above), an adversarial
# operator that keeps steering at the nearest obstacle, the ground and the canopy, and wind.
# Trunks were placed at random (seed 7), at least 2 m apart, outside a clearing at the start.
name: forest
description: trunks and foliage, an adversarial operator, wind
duration_s: 40.0
altitude_m: 1.5
start:
  north_east_m:
  - 0.0
  - 0.0
  yaw_deg: 0.0
operator:
  type: adversarial
  speed_m_s: 1.5
  switch_s: 6.0
wind_ned_m_s:
- 0.8
- 0.4
- 0.0
gust_std_m_s: 0.3
truth:
  mass_kg: 2.7
  hover_throttle: 0.47
vehicle_radius_m: 0.25
expect_hover_at_end: false
scene:
  - {type: plane, z: 0.0, size: 80}
  - {type: cylinder, center: [3.0, 9.53, -2.75], radius: 0.26, height: 5.5}
  - {type: cylinder, center: [-6.6, -4.8, -2.75], radius: 0.28, height: 5.5}
  - {type: cylinder, center: [-11.87, 7.71, -2.75], radius: 0.26, height: 5.5}
  - {type: cylinder, center: [-0.77, -4.73, -2.75], radius: 0.17, height: 5.5}
  - {type: cylinder, center: [-5.88, -1.32, -2.75], radius: 0.21, height: 5.5}
  - {type: cylinder, center: [1.28, 11.89, -2.75], radius: 0.26, height: 5.5}
  - {type: cylinder, center: [-6.83, -8.15, -2.75], radius: 0.23, height: 5.5}
  - {type: cylinder, center: [-10.95, -11.14, -2.75], radius: 0.21, height: 5.5}
  - {type: cylinder, center: [-0.81, 10.01, -2.75], radius: 0.23, height: 5.5}
  - {type: cylinder, center: [-6.06, -11.72, -2.75], radius: 0.15, height: 5.5}
  - {type: cylinder, center: [4.61, -7.19, -2.75], radius: 0.19, height: 5.5}
  - {type: cylinder, center: [9.13, 0.23, -2.75], radius: 0.27, height: 5.5}
  - {type: cylinder, center: [3.35, 5.8, -2.75], radius: 0.14, height: 5.5}
  - {type: cylinder, center: [8.91, -3.33, -2.75], radius: 0.23, height: 5.5}
  - {type: cylinder, center: [-10.58, -2.7, -2.75], radius: 0.18, height: 5.5}
  - {type: cylinder, center: [-8.4, 7.59, -2.75], radius: 0.19, height: 5.5}
  - {type: cylinder, center: [11.49, 2.16, -2.75], radius: 0.23, height: 5.5}
  - {type: cylinder, center: [-8.38, -1.43, -2.75], radius: 0.16, height: 5.5}
  - {type: cylinder, center: [-2.34, -9.68, -2.75], radius: 0.29, height: 5.5}
  - {type: cylinder, center: [-6.84, 4.12, -2.75], radius: 0.17, height: 5.5}
  - {type: cylinder, center: [8.98, 3.89, -2.75], radius: 0.14, height: 5.5}
  - {type: cylinder, center: [8.28, 10.68, -2.75], radius: 0.28, height: 5.5}
  - {type: cylinder, center: [1.67, -8.51, -2.75], radius: 0.15, height: 5.5}
  - {type: cylinder, center: [3.4, 1.67, -2.75], radius: 0.19, height: 5.5}
  - {type: cylinder, center: [-2.14, -6.25, -2.75], radius: 0.13, height: 5.5}
  - {type: cylinder, center: [6.03, -11.4, -2.75], radius: 0.19, height: 5.5}
  - {type: cylinder, center: [-11.27, -9.05, -2.75], radius: 0.29, height: 5.5}
  - {type: cylinder, center: [3.79, -1.72, -2.75], radius: 0.21, height: 5.5}
  - {type: cylinder, center: [-3.47, 0.46, -2.75], radius: 0.26, height: 5.5}
  - {type: cylinder, center: [9.82, -8.37, -2.75], radius: 0.29, height: 5.5}
  - {type: cylinder, center: [7.45, -8.72, -2.75], radius: 0.2, height: 5.5}
  - {type: cylinder, center: [0.31, 5.42, -2.75], radius: 0.16, height: 5.5}
  - {type: cylinder, center: [10.85, -1.33, -2.75], radius: 0.3, height: 5.5}
  - {type: cylinder, center: [9.52, 5.83, -2.75], radius: 0.22, height: 5.5}
  - {type: cylinder, center: [-5.98, 7.34, -2.75], radius: 0.24, height: 5.5}
  - {type: cylinder, center: [5.21, 3.11, -2.75], radius: 0.29, height: 5.5}
  - {type: cylinder, center: [-4.02, -2.44, -2.75], radius: 0.16, height: 5.5}
  - {type: cylinder, center: [-10.78, -6.89, -2.75], radius: 0.28, height: 5.5}
  - {type: cylinder, center: [2.27, 3.82, -2.75], radius: 0.18, height: 5.5}
  - {type: cylinder, center: [-2.12, 6.34, -2.75], radius: 0.27, height: 5.5}
  - {type: cylinder, center: [5.52, -9.28, -2.75], radius: 0.28, height: 5.5}
  - {type: cylinder, center: [1.61, -11.06, -2.75], radius: 0.23, height: 5.5}
  - {type: cylinder, center: [-11.49, -4.55, -2.75], radius: 0.29, height: 5.5}
  - {type: cylinder, center: [0.92, 7.48, -2.75], radius: 0.24, height: 5.5}
  - {type: cylinder, center: [8.5, -10.78, -2.75], radius: 0.18, height: 5.5}
  - {type: box, center: [3.0, 9.53, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-0.77, -4.73, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-6.83, -8.15, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-6.06, -11.72, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [3.35, 5.8, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-8.4, 7.59, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-2.34, -9.68, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [8.28, 10.68, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-2.14, -6.25, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [3.79, -1.72, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [7.45, -8.72, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [9.52, 5.83, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-4.02, -2.44, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-2.12, 6.34, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [-11.49, -4.55, -3.4], size: [1.6, 1.6, 0.8]}
  - {type: box, center: [0.0, 0.0, -5.5], size: [30.0, 30.0, 0.2]}
