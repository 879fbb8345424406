title: "CV-MPC against the baselines (paper Fig. 4)"
description: >-
  60 random goals from the centre (seed 0, the same goals for every controller) with the paper cube
  (mu 0.3): CV-MPC and the learned one-step cost, each on an ensemble of K = 80 trained here (one
  collection, two trainings: the training target follows the controller), the demonstrator
  `mpc-friction` (true mu), `mpc-biased` (believes mu 0.6) and `mpc-orientation` (a strong level-tray
  cost). Each baseline is compared with `cvmpc` on the same goals. The demonstrations are those of the
  shipped models (scripts/make-default-model.sh): 50 from the centre, 50 from the left start, 30 from
  the centre by the hasty demonstrator, the nominal mu drawn per episode in [0.3, 1.0] (64 of the 130
  slip: 14 of the centre's, 40 of the left start's, 10 of the hasty ones) -- not the paper's 50 from
  the centre alone, which with the gentler demonstrator before session 12 carried no slip (0 of 50),
  leaving a value ensemble nothing to be pessimistic about (README, 'Demonstrations with slips').
paired: controller
sweeps:
  main:
    eval: {object: cube, episodes: 60, seed: 0, start: center}
    collect:  # the shipped models' demonstrations (scripts/make-default-model.sh), see the description
      - {episodes: 50, object: cube, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 50, object: cube, start: left, seed: 1, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 30, object: cube, start: center, seed: 2, controller: ../controllers/_demonstrator-hasty.yaml,
         mu_max: 1.0}
    train: {ensemble: 80, seed: 0}
    grid:
      controller: [cvmpc, mpc-friction, mpc-biased, mpc-orientation, mpc-learned-cost]
paper:
  source: "Fig. 4"
  note: >-
    CV-MPC performs comparably to the demonstrator with the true object properties (MPC_friction)
    and surpasses the other baselines in success or in dynamic behaviour (bar charts; the numbers
    are in the figure only).
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py); "comparable" and
    # "high" are our thresholds: the figure's numbers are not in the LaTeX
    - text: "CV-MPC succeeds about as often as the demonstrator with the true object properties (MPC_friction)."
      paper: "comparable (figure only)"
      check: {kind: within, a: {controller: cvmpc}, b: {controller: mpc-friction}, by: 10}
    - text: "CV-MPC's motions are about as fast as MPC_friction's (similar dynamic behaviour)."
      paper: "similar (figure only)"
      check: {kind: within, a: {controller: cvmpc}, b: {controller: mpc-friction}, metric: v_max, by: 0.1}
    - text: "CV-MPC significantly outperforms the demonstrator that believes a wrong friction coefficient
        (MPC_biased)."
      paper: "significantly higher (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: mpc-biased}, significant: true}
    - text: "MPC_orientation achieves a high success rate."
      paper: "high (figure only)"
      check: {kind: at_least, cell: {controller: mpc-orientation}, success: 80}
    - text: "MPC_orientation is notably slower than CV-MPC."
      paper: "notably slower (figure only)"
      check: {kind: greater, a: {controller: mpc-orientation}, b: {controller: cvmpc}, metric: time_median_s}
    - text: "MPC_orientation is conservative: it tilts the tray less than CV-MPC."
      paper: "conservative (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: mpc-orientation}, metric: alpha_max_deg}
    - text: "MPC_learned_cost succeeds less often than CV-MPC (sparse cost, no long-horizon reasoning)."
      paper: "worse (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: mpc-learned-cost}}
