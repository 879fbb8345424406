title: "Ensemble size K × pessimism λ, value ensemble (paper Fig. 3a)"
description: >-
  CV-MPC (`cvmpc`, initial-state pessimism) with the first K members of a 100-member value ensemble,
  for each pessimism λ; 20 random goals from the centre per cell, the same goals (seed 0) in every
  cell, the paper cube (mu 0.3). The value-term weight is fixed at 200 (Eq. 2 has no prefactor: the
  term's strength falls as weight / λ, as with the paper's λ alone); weight 200 at λ = 20 is the
  shipped controller's weight / λ of 10. The demonstrations are those of the shipped models
  (scripts/make-default-model.sh): 50 from the centre, 50 from the left start, 30 from the centre by
  the hasty demonstrator, the nominal mu drawn per episode in [0.3, 1.0] (64 of the 130 slip: 14 of
  the centre's, 40 of the left start's, 10 of the hasty ones) -- not the paper's 50 from the centre
  alone, which with the gentler demonstrator before session 12 carried no slip (0 of 50), leaving a
  value ensemble nothing to be pessimistic about (README, 'Demonstrations with slips').
sweeps:
  main:
    eval: {controller: cvmpc, object: cube, episodes: 20, seed: 0, start: center, weight: 200.0}
    collect:  # the shipped models' demonstrations (scripts/make-default-model.sh), see the description
      - {episodes: 50, object: cube, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 50, object: cube, start: left, seed: 1, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 30, object: cube, start: center, seed: 2, controller: ../controllers/_demonstrator-hasty.yaml,
         mu_max: 1.0}
    train: {ensemble: 100, seed: 0}
    grid:
      members: [5, 10, 20, 40, 80, 100]
      lam: [1.0, 2.0, 5.0, 10.0, 20.0, 50.0]
paper:
  source: "Fig. 3a"
  note: >-
    λ = 20 and K = 80 give the best success, and the success is robust across a range of K and λ
    (the heatmap's numbers are in the figure only, not in the LaTeX).
  cells:
    - {values: {members: 80, lam: 20.0}, text: "best"}
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py)
    - text: "K = 80 with λ = 20 gives the best success of the heatmap (ties count)."
      check: {kind: best_at, at: {members: 80, lam: 20.0}}
    - text: "The success is robust across a range of K and λ (our reading, the figure's numbers not being in the
        LaTeX: every cell with K ≥ 20 and λ ≥ 5 succeeds in 80 % or more)."
      paper: "robust across a range (figure only)"
      check: {kind: at_least, each: {members: [20, 40, 80, 100], lam: [5.0, 10.0, 20.0, 50.0]}, success: 80}
