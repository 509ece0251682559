# Section 6.6 (lines 2038-2068): Chapter 5 initial states and slots, k_ij = 0.5, Table 6.1 read as: every
# sample vehicle i receives is tau_i old; (6.14) checked with the text's bound tau = 0.3 s.
name: thesis-6.1
description: 'Section 6.6, Theorem 6.1: constant delays of Table 6.1, gains of Table 6.2, formation at rest'
duration_s: 60
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: thm6.1
  gains: {k_v: 3, k_p: 1, k_d: 1, k_beta: 40, k_q: 40, k_omega: 40}
  reference: {type: rest}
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
    weight: 0.5
  - between: [1, 3]
    weight: 0.5
  - between: [2, 3]
    weight: 0.5
  - between: [2, 4]
    weight: 0.5
  latency:
    bound_s: 0.3
    per_receiver: {1: 0.1, 2: 0.15, 3: 0.2, 4: 0.2}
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
