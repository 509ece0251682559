# Section 6.6, Theorem 6.2: tau_ij(t) = tau~_i |sin(0.5 t)| with tau~ of Table 6.1, alpha(0) = alpha_dot(0) = 0.
# k_Omega = 80 with J_z = 0.04 is marginal at 1 kHz under a plain zero-order hold; damping: matched.
name: thesis-6.2
description: 'Section 6.6, Theorem 6.2: time-varying delays tau_i |sin 0.5t|, gains of Table 6.2'
duration_s: 60
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: thm6.2
  gains: {k_v: 3, k_p: 1.5, k_d: 1.5, k_beta: 50, k_q: 80, k_omega: 80, l_p: 1, l_d: 1}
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
    bound_s: 0.2
    per_receiver:
      1: {kind: abs_sine, tau_s: 0.1, omega_rad_s: 0.5}
      2: {kind: abs_sine, tau_s: 0.15, omega_rad_s: 0.5}
      3: {kind: abs_sine, tau_s: 0.2, omega_rad_s: 0.5}
      4: {kind: abs_sine, tau_s: 0.2, omega_rad_s: 0.5}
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
