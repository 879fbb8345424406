description: >-
  The demonstrator: STORM-style sampling MPC with the friction-cone cost of the object's
  true mass, CoM and mu (paper supplementary, after Heins & Schoellig).
base: _base
friction_cone: {weight: 2000.0}
friction_model: {contact_inset: 0.005, distribution: proportional}
