title: "Improving over a biased demonstrator (paper Fig. 6)"
description: >-
  The demonstrator believes mu = 0.6 (`mpc-friction` with nominal mu 0.6, i.e. `mpc-biased`) on
  cubes whose true mu is 0.5, 0.4, 0.3 or 0.2 (config/studies/objects/). For each cube, 50
  demonstrations from the centre by that demonstrator train a value ensemble (K = 80); CV-MPC on it
  and the biased demonstrator itself then run the same 20 goals (seed 0), paired. The demonstrator's
  own cell says how often it failed on that cube, i.e. how many failures its demonstrations hold to
  learn from.
paired: controller
sweeps:
  main:
    eval: {object: cube, episodes: 20, seed: 0, start: center}
    collect: {episodes: 50, object: "{object}", start: center, seed: 0, controller: mpc-friction, mu: 0.6}
    train: {ensemble: 80, seed: 0}
    grid:
      object: [objects/cube_mu0.5.yaml, objects/cube_mu0.4.yaml, cube, objects/cube_mu0.2.yaml]
      controller: [mpc-biased, cvmpc]
paper:
  source: "Fig. 6"
  note: >-
    As the true mu falls below the demonstrator's belief of 0.6, CV-MPC succeeds more often than
    the demonstrator: it learns from the demonstrator's failures (20 trials per mu; numbers in the
    figure only).
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py)
    - text: "Over the four true mu below the demonstrator's belief, CV-MPC succeeds more often than the biased
        demonstrator it learned from (80 paired trials)."
      paper: "CV-MPC higher (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: mpc-biased}, significant: true}
    - text: "At the true mu of 0.3, CV-MPC succeeds more often than the biased demonstrator."
      paper: "CV-MPC higher as mu falls (figure only)"
      check: {kind: greater, a: {object: cube, controller: cvmpc}, b: {object: cube, controller: mpc-biased}}
    - text: "At the lowest true mu, 0.2, CV-MPC succeeds more often than the biased demonstrator."
      paper: "CV-MPC higher as mu falls (figure only)"
      check: {kind: greater, a: {object: objects/cube_mu0.2.yaml, controller: cvmpc},
              b: {object: objects/cube_mu0.2.yaml, controller: mpc-biased}}
