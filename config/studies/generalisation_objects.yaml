title: "Generalising to other convex objects (paper case study 1, table tab:gen1)"
description: >-
  A value ensemble (K = 80) trained on demonstrations with the real cube
  (config/objects/cube_real.yaml: 0.06 kg, CoM 0.025 m above the tray, mu 0.3), tested on it and on
  8 other shipped objects of the same mu that it never saw (other sizes, masses, shapes, CoM heights
  and offsets), 60 goals from the centre each (seed 0). The paper's test objects are real ones, ours
  simulated stand-ins: only the range compares, not object by object. The demonstrations follow the
  shipped models' recipe on the real cube (50 centre, 50 left, 30 hasty; nominal mu in [0.3, 1.0])
  rather than the paper's 50, for the slips (see kxlambda_value).
sweeps:
  main:
    eval: {controller: cvmpc, episodes: 60, seed: 0, start: center}
    collect:  # the shipped models' recipe (scripts/make-default-model.sh) on the real cube
      - {episodes: 50, object: cube_real, start: center, seed: 0, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 50, object: cube_real, start: left, seed: 1, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 30, object: cube_real, start: center, seed: 2, controller: ../controllers/_demonstrator-hasty.yaml,
         mu_max: 1.0}
    train: {ensemble: 80, seed: 0}
    grid:
      object: [cube_real, small_cube, brick, flat_box, offset_cube, puck, can, glass, top_heavy_box]
paper:
  source: "table tab:gen1 (real robot, 60 trials per object)"
  note: >-
    95.0 % on the training cube; 73.3–88.3 % on the 8 unseen convex objects (88.3, 73.3, 86.7,
    88.3, 83.3, 85.0, 78.3, 81.7 %).
  cells:
    - {values: {object: cube_real}, success: 95.0}
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py)
    - text: "CV-MPC succeeds in about 95 % of the trials with the training cube (our bar: 90 %)."
      check: {kind: at_least, cell: {object: cube_real}, success: 90}
    - text: "CV-MPC does best on the training cube."
      paper: "95.0 % against 73.3–88.3 %"
      check: {kind: best_at, at: {object: cube_real}}
    - text: "On each of the 8 unseen convex objects the success declines only marginally (our bar: 70 %)."
      paper: "73.3–88.3 %"
      check: {kind: at_least, each: {object: [small_cube, brick, flat_box, offset_cube, puck, can, glass,
                                              top_heavy_box]}, success: 70}
