title: "CV-MPC against the baselines (paper Fig. 4)"
description: >-
  60 random goals from the centre (seed 0, the same goals for every controller) with the paper
  cube (mu 0.3): CV-MPC and the learned one-step cost each on an ensemble of K = 80 trained on 50
  centre demonstrations (one collection, two trainings: the training target follows the
  controller), the demonstrator `mpc-friction` (true mu), `mpc-biased` (believes mu 0.6) and
  `mpc-orientation` (a strong level-tray cost). Each baseline is compared with `cvmpc` on the same
  goals.
paired: controller
sweeps:
  main:
    eval: {object: cube, episodes: 60, seed: 0, start: center}
    collect: {episodes: 50, object: cube, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
    train: {ensemble: 80, seed: 0}
    grid:
      controller: [cvmpc, mpc-friction, mpc-biased, mpc-orientation, mpc-learned-cost]
paper:
  source: "Fig. 4"
  note: >-
    CV-MPC performs comparably to the demonstrator with the true object properties (MPC_friction)
    and surpasses the other baselines in success or in dynamic behaviour (bar charts; the numbers
    are in the figure only).
