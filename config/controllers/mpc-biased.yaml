description: >-
  The demonstrator with wrong nominal object properties: its friction-cone cost believes mu = 0.6 (override with --mu). Paper baseline MPC_biased.
base: mpc-friction
nominal: {mu: 0.6}            # what the controller believes; the object's true mu is in its YAML
