title: "Ensemble size K × pessimism λ, value ensemble (paper Fig. 3a)"
description: >-
  CV-MPC (`cvmpc`, initial-state pessimism) with the first K members of a 100-member value ensemble
  trained on 50 demonstrations of the paper cube (mu 0.3) from the centre start, for each pessimism
  λ; 20 random goals per cell, the same goals (seed 0) in every cell. The demonstrator is
  `mpc-friction` with its nominal mu drawn per episode in [0.3, 1.0] (as scripts/make-default-model.sh),
  so the demonstrations hold slips to learn from. The value-term weight is fixed at 100 (Eq. 2 has
  no prefactor: the term's strength falls as weight / λ, the paper's λ alone); weight 100 at λ = 20
  is the shipped controller's weight / λ of 5.
sweeps:
  main:
    eval: {controller: cvmpc, object: cube, episodes: 20, seed: 0, start: center, weight: 100.0}
    collect: {episodes: 50, object: cube, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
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
