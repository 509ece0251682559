# The square formation of Section 5.6 (four aircraft, the same initial states as thesis-5.1), flown by
# a law of our own: see docs/laws.md.
name: pd-consensus
description: 'A PD consensus formation law with a saturated velocity term (examples/laws/pd_consensus.py) on the square of Section 5.6'
duration_s: 40
sim: {control_rate_hz: 1000, physics_rate_hz: 1000, damping: matched, log_rate_hz: 100}
vehicle:
  mass_kg: 3.0
  inertia_kg_m2: [0.13, 0.13, 0.04]
  gravity_m_s2: 9.8
formation:
  law: ./pd_consensus.py:PDConsensus
  gains: {k_p: 0.2, k_v: 1.0}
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
    weight: 1
  - between: [1, 3]
    weight: 1
  - between: [2, 3]
    weight: 1
  - between: [2, 4]
    weight: 1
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
