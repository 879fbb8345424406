title: "Ensemble size K × pessimism λ, learned one-step cost (paper Fig. 3b)"
description: >-
  The `mpc-learned-cost` baseline: the first K members of a 100-member ensemble of one-step slip costs
  (regressed on the cost labels instead of the Bellman target), trained on the same demonstrations as
  the value-ensemble heatmap (kxlambda_value; one collection, shared through the cache), for each
  pessimism λ; 20 goals from the centre per cell (seed 0). The term's weight stays the controller's
  (100). The demonstrations are those of the shipped models (scripts/make-default-model.sh): 50 from
  the centre, 50 from the left start, 30 from the centre by the hasty demonstrator, the nominal mu
  drawn per episode in [0.3, 1.0] (64 of the 130 slip: 14 of the centre's, 40 of the left start's, 10
  of the hasty ones) -- not the paper's 50 from the centre alone, which with the gentler demonstrator
  before session 12 carried no slip (0 of 50), leaving a value ensemble nothing to be pessimistic
  about (README, 'Demonstrations with slips').
sweeps:
  main:
    eval: {controller: mpc-learned-cost, object: cube, episodes: 20, seed: 0, start: center}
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
  source: "Fig. 3b"
  note: >-
    Lower success than the value functions overall; K = 100 is best, and the success is high only
    at λ = 1, dropping sharply at other λ (numbers in the figure only).
  cells:
    - {values: {members: 100, lam: 1.0}, text: "best"}
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py)
    - text: "K = 100 with λ = 1 gives the learned cost's best success (ties count)."
      check: {kind: best_at, at: {members: 100, lam: 1.0}}
    - text: "The success drops sharply at λ other than 1 (our bar: λ = 1 beats the other λ by more than 20
        points, all K pooled)."
      paper: "high only at λ = 1 (figure only)"
      check: {kind: greater, a: {lam: 1.0}, b: {lam: [2.0, 5.0, 10.0, 20.0, 50.0]}, by: 20}
    - text: "The learned one-step cost succeeds less often overall than the value ensemble (Fig. 3a), every cell
        of each heatmap pooled."
      paper: "lower overall (figure only)"
      check: {kind: greater, a: {study: kxlambda_value}, b: {}}
