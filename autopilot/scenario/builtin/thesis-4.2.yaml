# Section 4.6, Theorem 4.2: theta(0) = theta_dot(0) = xi_hat(0) = nu(0) = 0 (psi(0) = 0, not given).
name: thesis-4.2
description: 'Section 4.6, Theorem 4.2: tracking without linear velocity (observer (4.39)), Table 4.1'
duration_s: 60
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: thm4.2
  gains: {k_p: 1.5, k_d: 1.5, k_q: 40, k_omega: 30, k_beta: 40, k_r: 0.3, k_v: 0.5, l_p: 1.5, l_v: 0.8, k_psi: 1}
  reference: {type: thesis-ch4}
  vehicles:
  - {id: 1}
initial:
  vehicles:
  - id: 1
    pos_ned_m: [-2, 5, -1]
    vel_ned_m_s: [0, 0, 0]
