# Theorem 5.1's formation of four (Section 5.6, as thesis-5.1) flown on RotorPy 3.0's Hummingbird:
#   sitl scenario examples/rotorpy-hummingbird-5.1.yaml --plant rotorpy
# The body is the Hummingbird's (rotorpy/vehicles/hummingbird_params.py: m = 0.5 kg,
# J = diag(3.65e-3, 3.68e-3, 7.03e-3) kg m^2, four rotors of k_eta 1500^2 = 12.53 N), the law's
# gains Table 5.1's: Assumption 4.1 is mass-normalised, and the attitude loop's discrete-time
# check (matched damping) passes at 250 Hz for this inertia (spectral radius 0.94), a rate
# RotorPy's RK45 step (about 1.6 ms) keeps affordable. RotorPy's own motor lag (5 ms), rotor
# and parasitic drag act; the checker only knows the rotors' total thrust.
name: rotorpy-hummingbird-5.1
description: 'Theorem 5.1 (full state) on RotorPy''s Hummingbird: square formation translating with v_d(t)'
duration_s: 30
sim: {control_rate_hz: 250, physics_rate_hz: 250, damping: matched, log_rate_hz: 50}
vehicle:
  mass_kg: 0.5
  inertia_kg_m2: [0.00365, 0.00368, 0.00703]
  gravity_m_s2: 9.81
  max_thrust_n: 50.13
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
