# A vehicle pushed up into a ceiling with a hover throttle believed 0.50 where 0.47 flies and
# not learnt: at rest the model takes it as accelerating down at g (1 - 0.47/0.50) = 0.59 m/s^2.
# The robust chain's measured delta_a (docs/design.md, "One robust barrier") against it:
# tests/sim/test_robust_barrier.py and scripts/robust_bound_campaign.py fly it.
name: unlearnt-hover
description: pushed into a ceiling with a hover throttle believed 6% high and not learnt
duration_s: 12.0
altitude_m: 1.3
operator:
  type: constant
  velocity_ned_m_s: [0.0, 0.0, -0.6]
truth:
  hover_throttle: 0.47
scene:
  - {type: plane, z: 0.0, size: 40}
  - {type: box, center: [0.0, 0.0, -3.1], size: [20.0, 20.0, 0.2]}
app:
  px4:
    hover_throttle: 0.50
    hover_throttle_from_px4: false
    adapt_hover_throttle: false
    hover_throttle_uncertainty: 0.0
