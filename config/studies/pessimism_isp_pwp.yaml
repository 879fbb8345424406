title: "Initial-state against point-wise pessimism (paper appendix, fig:pwp_isp)"
description: >-
  The same value ensemble (K = 80) blended by initial-state pessimism (`cvmpc`: log-sum-exp of the
  members' returns, Eq. 2) or point-wise pessimism (`cvmpc-pwp`: log-sum-exp at every horizon step),
  60 goals from the centre (seed 0), paired on the same goals. The demonstrations are those of the
  shipped models (scripts/make-default-model.sh): 50 from the centre, 50 from the left start, 30
  from the centre by the hasty demonstrator, the nominal mu drawn per episode in [0.3, 1.0] (31 of
  the 130 slip) -- not the paper's 50 from the centre, which here carry no slip (0 of 50 in this
  runner's smoke run; 0 of 16 by the hasty demonstrator), leaving a value ensemble nothing to be
  pessimistic about (README, 'Demonstrations with slips').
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
      controller: [cvmpc, cvmpc-pwp]
paper:
  source: "appendix figure fig:pwp_isp"
  note: >-
    Over-pessimism makes PWP succeed in less than 50 % of the episodes while ISP succeeds in 100 %,
    and PWP's successful motions are less dynamic (lower tilt and speeds).
  cells:
    - {values: {controller: cvmpc}, success: 100.0}
    - {values: {controller: cvmpc-pwp}, text: "< 50"}
