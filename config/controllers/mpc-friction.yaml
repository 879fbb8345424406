description: >-
  The demonstrator: STORM-style sampling MPC with the friction-cone cost of the object's
  true mass, CoM and mu (paper supplementary, after Heins & Schoellig).
base: _base
friction_cone: {weight: 2000.0}
friction_model: {contact_inset: 0.005, distribution: proportional}
# a lighter yaw price on the approach (rho 0.5 in _base): with the guide particles ending the drift
# after arrival, the price only slowed the move (left start, 12 goals: 11/12, median 3.66 s -> 12/12,
# 2.44 s). CV-MPC keeps 0.5: without a friction model the yaw price also restrains its start (4 of 12
# left-start goals slipped at 0.75-0.8 m/s with 0.2). docs/agile-motion.md, session 7.
goal: {approach_radius: 0.2}
