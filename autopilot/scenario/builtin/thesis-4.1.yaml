# Section 4.6 (lines 1322-1347): m = 3 kg, J = diag(0.13, 0.13, 0.04), p(0) = (-2, 5, -1), at rest, level;
# p_d(t) = (10 cos(0.1t + 2), 10 sin(0.1t + 2.4), t) (4.46); Table 4.1 row Theorem 4.1.
name: thesis-4.1
description: 'Section 4.6, Theorem 4.1: one VTOL tracking p_d(t) of (4.46), full state, Table 4.1'
duration_s: 60
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: thm4.1
  gains: {k_p: 0.3, k_d: 0.5, k_q: 40, k_omega: 30, k_beta: 10}
  reference: {type: thesis-ch4}
  vehicles:
  - {id: 1}
initial:
  vehicles:
  - id: 1
    pos_ned_m: [-2, 5, -1]
    vel_ned_m_s: [0, 0, 0]
