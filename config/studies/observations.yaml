title: "Observation sets of the value functions (paper appendix tables tab:same_loc, tab:diff_start_loc)"
description: >-
  Value ensembles (K = 80) on each observation set -- full [p, v, a, R], vel_acc_rot [v, a, R],
  vel_acc [v, a], rot [R] -- trained on the same 50 demonstrations from the centre start (the
  paper's), tested on 60 goals from the centre (the training start) and 60 from the left start
  (goals on the right half: a start never seen in training). `cvmpc` expects vel_acc_rot; on the
  other sets it runs as a variant that differs only in the observation set. Caveat: 50 centre
  demonstrations by the true-mu demonstrator (nominal mu in [0.3, 1.0]) held no slip in this
  runner's smoke run (0 of 50); without slips every observation set learns a constant value, so
  check the collection's slip count (`cvmpc collect` prints it) before reading this table.
sweeps:
  main:
    eval: {controller: cvmpc, object: cube, episodes: 60, seed: 0}
    collect: {episodes: 50, object: cube, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
    train: {ensemble: 80, seed: 0}
    grid:
      train.obs: [full, vel_acc_rot, vel_acc, rot]
      start: [center, left]
paper:
  source: "appendix tables tab:same_loc (same start) and tab:diff_start_loc (different start)"
  note: >-
    Same start: full, vel_acc_rot and rot succeed in 100 %, vel_acc (no rotation) in 5 %.
    Different start: rot is best (66.7 %), vel_acc_rot 56.7 %, full 28.3 % (the position does not
    generalise to another start), vel_acc 5 %.
  cells:
    - {values: {train.obs: full, start: center}, success: 100.0}
    - {values: {train.obs: vel_acc_rot, start: center}, success: 100.0}
    - {values: {train.obs: vel_acc, start: center}, success: 5.0}
    - {values: {train.obs: rot, start: center}, success: 100.0}
    - {values: {train.obs: full, start: left}, success: 28.33}
    - {values: {train.obs: vel_acc_rot, start: left}, success: 56.67}
    - {values: {train.obs: vel_acc, start: left}, success: 5.0}
    - {values: {train.obs: rot, start: left}, success: 66.67}
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py)
    - text: "From the training start, every observation set with the rotation (full, vel_acc_rot, rot) succeeds in
        (about) every episode."
      check: {kind: at_least, each: {train.obs: [full, vel_acc_rot, rot], start: center}, success: 95}
    - text: "From the training start, the set without the rotation (vel_acc) mostly fails: the rotation is the
        critical observation."
      check: {kind: below, cell: {train.obs: vel_acc, start: center}, success: 50}
    - text: "From a start never seen in training, the rotation alone (rot) generalises best."
      paper: "rot 66.7 %, the best"
      check: {kind: best_at, among: {start: left}, at: {train.obs: rot}}
    - text: "From the unseen start the sets rank rot > vel_acc_rot > full > vel_acc: the position hinders
        generalising, the rotation is needed."
      check: {kind: order, cells: [{train.obs: rot, start: left}, {train.obs: vel_acc_rot, start: left},
                                   {train.obs: full, start: left}, {train.obs: vel_acc, start: left}]}
