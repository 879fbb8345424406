title: "Initial-state against point-wise pessimism (paper appendix, fig:pwp_isp)"
description: >-
  The same value ensemble (K = 80) blended by initial-state pessimism (`cvmpc`: log-sum-exp of the
  members' returns, Eq. 2) or point-wise pessimism (`cvmpc-pwp`: log-sum-exp at every horizon step),
  60 goals from the centre (seed 0), paired on the same goals. The demonstrations are those of the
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
      controller: [cvmpc, cvmpc-pwp]
paper:
  source: "appendix figure fig:pwp_isp"
  note: >-
    Over-pessimism makes PWP succeed in less than 50 % of the episodes while ISP succeeds in 100 %,
    and PWP's successful motions are less dynamic (lower tilt and speeds).
  cells:
    - {values: {controller: cvmpc}, success: 100.0}
    - {values: {controller: cvmpc-pwp}, text: "< 50"}
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py)
    - text: "Initial-state pessimism (ISP, cvmpc) succeeds in (about) every episode."
      check: {kind: at_least, cell: {controller: cvmpc}, success: 95}
    - text: "Over-pessimism makes point-wise pessimism (PWP) succeed in less than half of the episodes."
      check: {kind: below, cell: {controller: cvmpc-pwp}, success: 50}
    - text: "ISP succeeds more often than PWP."
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: cvmpc-pwp}, significant: true}
    - text: "PWP's successful motions are less dynamic: they tilt the tray less than ISP's."
      paper: "lower for PWP (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: cvmpc-pwp}, metric: alpha_max_deg}
    - text: "PWP's successful motions are less dynamic: a lower peak speed than ISP's."
      paper: "lower for PWP (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: cvmpc-pwp}, metric: v_max}
    - text: "PWP's successful motions are less dynamic: a lower peak angular speed than ISP's."
      paper: "lower for PWP (figure only)"
      check: {kind: greater, a: {controller: cvmpc}, b: {controller: cvmpc-pwp}, metric: omega_max}
