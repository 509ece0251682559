# Section 5.6 (lines 1696-1733): 4 aircraft, m = 3 kg, J = diag(0.13, 0.13, 0.04), square slots (5.57),
# edges {(1,2),(1,3),(2,3),(2,4)}, theta(0) = theta_dot(0) = 0 (5.58), Table 5.1 row Theorem 5.1.
name: thesis-5.1
description: 'Section 5.6, Theorem 5.1 (full state): square formation translating with v_d(t), gains of Table 5.1'
duration_s: 40
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: thm5.1
  gains: {k_v: 5, k_p: 1.5, k_d: 1.5, k_beta: 20, k_q: 20, k_omega: 20}
  reference: {type: thesis-ch5}
  vehicles:
  - id: 1
    slot_ned_m: [2, 2, 0]
  - id: 2
    slot_ned_m: [-2, 2, 0]
  - id: 3
    slot_ned_m: [-2, -2, 0]
  - id: 4
    slot_ned_m: [2, -2, 0]
  links:
  - between: [1, 2]
    weight: 2
  - between: [1, 3]
    weight: 2
  - between: [2, 3]
    weight: 2
  - between: [2, 4]
    weight: 2
initial:
  vehicles:
  - id: 1
    pos_ned_m: [14, 0, 2]
    vel_ned_m_s: [-0.1, 0.9, -0.1]
  - id: 2
    pos_ned_m: [10, -1, 2]
    vel_ned_m_s: [-0.5, -0.8, 0.3]
  - id: 3
    pos_ned_m: [6, 0, -2]
    vel_ned_m_s: [-0.2, 0.4, -0.4]
  - id: 4
    pos_ned_m: [9, -4, 1]
    vel_ned_m_s: [0.8, -0.1, 0.1]
