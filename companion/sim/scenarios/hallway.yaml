# Experiment A of the paper: a constant 1 m/s along +x at 1.3 m through an obstacle-filled
# hallway: deflected around obstacles (points A and B), over a low one (point C), and into a
# dead end, where the vehicle must come to a hover (point D).
name: hallway
description: 1 m/s along +x at 1.3 m through a hallway with obstacles, ending in a dead end
duration_s: 40.0
altitude_m: 1.3
start: {north_east_m: [0.0, 0.0], yaw_deg: 0.0}
operator: {type: constant, velocity_ned_m_s: [1.0, 0.0, 0.0]}
wind_ned_m_s: [0.0, 0.0, 0.0]
gust_std_m_s: 0.0
truth: {mass_kg: 2.58, hover_throttle: 0.5}
vehicle_radius_m: 0.25
expect_hover_at_end: true
scene:
  - {type: plane, z: 0.0, size: 60}
  - {type: box, center: [10.0, 3.0, -1.5], size: [24.0, 0.2, 3.0]}     # left wall (east +)
  - {type: box, center: [10.0, -3.0, -1.5], size: [24.0, 0.2, 3.0]}    # right wall
  - {type: box, center: [20.5, 0.0, -1.5], size: [0.2, 6.2, 3.0]}      # the dead end
  - {type: cylinder, center: [4.0, 1.2, -1.5], radius: 0.2, height: 3.0}
  - {type: box, center: [8.0, -1.5, -1.0], size: [0.6, 0.8, 2.0]}
  - {type: cylinder, center: [12.0, 1.1, -1.5], radius: 0.25, height: 3.0}
  - {type: box, center: [16.0, -1.3, -1.5], size: [0.5, 0.5, 3.0]}
  - {type: box, center: [14.0, 0.0, -0.35], size: [0.6, 1.6, 0.7]}     # low, on the line: over it (point C)
