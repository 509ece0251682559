# Section 5.6, Theorem 5.2. Table 5.1 gives no observer gains L_p, L_v: we use L_p = 4, L_v = 2, which
# satisfy (5.38) (k_q k_beta = 3000 > (T_b/m)^2 (1/(L_p-L_v) + L_p^2/L_v^3) = 401). xi~(0) = 0 means
# xi_hat(0) = xi(0) = p(0) - theta(0) = p(0); nu(0) = 0; psi(0) = (0, 1, -1).
name: thesis-5.2
description: Section 5.6, Theorem 5.2 (no linear velocity, observer (5.37)), gains of Table 5.1
duration_s: 60
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: thm5.2
  gains: {k_v: 1.5, k_p: 0.8, k_d: 0.8, k_beta: 30, k_q: 100, k_omega: 50, k_psi: 1, l_p: 4.0, l_v: 2.0}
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
    weight: 0.4
  - between: [1, 3]
    weight: 0.4
  - between: [2, 3]
    weight: 0.4
  - between: [2, 4]
    weight: 0.4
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
  defaults:
    aux:
      xi_hat: pos
      nu: [0, 0, 0]
      psi: [0, 1, -1]
