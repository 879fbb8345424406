title: "Initial-state against point-wise pessimism (paper appendix, fig:pwp_isp)"
description: >-
  The same value ensemble (K = 80, 50 centre demonstrations of the cube) blended by initial-state
  pessimism (`cvmpc`: log-sum-exp of the members' returns, Eq. 2) or point-wise pessimism
  (`cvmpc-pwp`: log-sum-exp at every horizon step), 60 goals from the centre (seed 0), paired on the
  same goals.
paired: controller
sweeps:
  main:
    eval: {object: cube, episodes: 60, seed: 0, start: center}
    collect: {episodes: 50, object: cube, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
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
