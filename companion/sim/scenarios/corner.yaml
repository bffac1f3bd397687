name: corner
description: an L-shaped corridor 2.5 m wide with floor and ceiling, flown into its outer wall
duration_s: 20
altitude_m: 1.3
operator: {type: constant, velocity_ned_m_s: [1.5, 0.0, 0.0]}
expect_hover_at_end: true
scene:
  - {type: plane, z: 0.0, size: 60}
  - {type: plane, z: -2.63, size: 60}
  - {type: box, center: [5.07, -1.43, -1.3], size: [16.0, 0.2, 2.6]}    # right wall y=-1.33
  - {type: box, center: [2.07, 1.37, -1.3], size: [10.0, 0.2, 2.6]}     # left wall to the corner (x<7.07)
  - {type: box, center: [13.2, 0.0, -1.3], size: [0.2, 6.0, 2.6]}       # outer (end) wall x=13.1
  - {type: box, center: [10.1, 7.0, -1.3], size: [0.2, 12.0, 2.6]}      # the turn's far side
  - {type: box, center: [-2.9, 0.0, -1.3], size: [0.2, 3.0, 2.6]}       # behind the start
