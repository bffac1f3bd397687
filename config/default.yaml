# Defaults of the composite-CBF safety filter: the paper's Table II and its vehicle.
# SI units everywhere (m, s, rad, N, kg). Every key is checked at start-up:
# `companion check-config FILE` explains any error.

vehicle:
  mass_kg: 2.58          # take-off mass of the paper's quadrotor
  gravity_m_s2: 9.81

cbf:                     # composite collision CBF h1, eqs. (13)-(16)
  eps_m: 0.5             # safety radius around every obstacle point (epsilon)
  p0: -3.0               # poles of the exponential CBF chain (14), must be < 0
  p1: -2.0
  alpha1: 1.0            # class-K gain of condition (16)
  gamma: 40.0            # tanh saturation of (15)
  kappa: 20.0            # softmin sharpness of (15)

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
  max_qp_iterations: 4000

controller:              # geometric reference controller (10a)-(10c)
  K_x: [7.0, 7.0, 10.0]  # N/m per NED axis
  K_v: [7.5, 7.5, 9.0]   # N s/m per NED axis
  k_R: 6.0               # 1/s
  k_T: 15.0              # 1/s

loop:
  rate_hz: 100.0
