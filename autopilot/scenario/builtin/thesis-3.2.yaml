# Section 3.7 (lines 884-921): four spacecraft, J = diag(20, 20, 30) kg m^2, the initial attitudes and
# rates of the section, graph E2 = {(1,2),(1,4),(2,3)} with k^p_ij = 10, k^d_ij = 20, Table 3.1 row 3.2.
name: thesis-3.2
description: 'Theorem 3.2 (first approach): synchronisation without reference, tree E2, Table 3.1'
duration_s: 120
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, log_rate_hz: 50}
vehicle:
  type: rigid-body
  inertia_kg_m2: [20, 20, 30]
formation:
  law: thm3.2
  gains: {lam: 6, lam_link: 5}
  vehicles:
  - {id: 1}
  - {id: 2}
  - {id: 3}
  - {id: 4}
  links:
  - {between: [1, 2], weight: 10, weight_d: 20}
  - {between: [1, 4], weight: 10, weight_d: 20}
  - {between: [2, 3], weight: 10, weight_d: 20}
initial:
  defaults:
    aux:
      # (3.60) "Q-bar_i = Q-bar_ij = Phi_i(0) = (1, 0, 0, 0)": read in the section's own order (q, eta),
      # like Q_2(0) = (1, 0, 0, 0) above it (see docs/chapter3.md for the other reading);
      # "beta-dot_i = (0.1, 0.1, 0.1)" read as beta_i(0), the state of (3.38)
      qbar_xyzw: [1, 0, 0, 0]
      link_qbar_xyzw: [1, 0, 0, 0]
      phi_xyzw: [1, 0, 0, 0]
      beta_frd_rad_s: [0.1, 0.1, 0.1]
  vehicles:
  - id: 1
    quat_xyzw: [0, 0, 1, 0]
    rate_frd_rad_s: [-0.5, 0.5, -0.45]
  - id: 2
    quat_xyzw: [1, 0, 0, 0]
    rate_frd_rad_s: [0.5, -0.3, 0.1]
  - id: 3
    quat_xyzw: [0, 1, 0, 0]
    rate_frd_rad_s: [0.1, 0.6, -0.1]
  - id: 4
    quat_xyzw: [0, 0, -0.7071067811865476, 0.7071067811865476]
    rate_frd_rad_s: [0.4, 0.4, -0.5]
