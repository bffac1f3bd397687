name: tunnel
description: a tunnel 1.8 m wide and 2.2 m high, off the voxel grid, to a dead end 12 m in
duration_s: 20
altitude_m: 1.1
operator: {type: constant, velocity_ned_m_s: [1.5, 0.0, 0.0]}
expect_hover_at_end: true
scene:
  - {type: plane, z: 0.0, size: 60}
  - {type: box, center: [5.53, 0.0, -2.33], size: [18.0, 4.0, 0.26]}     # roof: 2.2 m above the floor
  - {type: box, center: [5.53, -1.03, -1.1], size: [18.0, 0.26, 2.2]}    # walls 0.9 m either side
  - {type: box, center: [5.53, 1.03, -1.1], size: [18.0, 0.26, 2.2]}
  - {type: box, center: [12.17, 0.0, -1.1], size: [0.3, 2.0, 2.2]}       # the dead end at x = 12.02
  - {type: box, center: [-3.6, 0.0, -1.1], size: [0.2, 2.0, 2.2]}        # closed behind the start
