title: "Generalising across object shapes from mixed demonstrations (paper case study 2, fig:household_obj)"
description: >-
  A value ensemble (K = 80) trained on 100 demonstrations, 20 with each of five of the hardest
  objects (the tall and top-heavy ones), tested on every shipped object but the cubes: 60 goals from
  the centre and 20 from the left start (goals on the right half), as the paper's 80 trials per
  object. The paper's household objects are real; ours are the shipped simulated objects.
sweeps:
  center:
    eval: {controller: cvmpc, episodes: 60, seed: 0, start: center}
    collect:
      - {episodes: 20, object: thin_tall_box, start: center, seed: 10, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: slim_cylinder, start: center, seed: 11, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: top_heavy_box, start: center, seed: 12, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: glass, start: center, seed: 13, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: can, start: center, seed: 14, controller: mpc-friction, mu_max: 1.0}
    train: {ensemble: 80, seed: 0}
    grid:
      object: [brick, can, flat_box, glass, offset_cube, puck, slim_cylinder, small_cube, thin_tall_box,
               top_heavy_box]
  left:
    eval: {controller: cvmpc, episodes: 20, seed: 0, start: left}
    collect:
      - {episodes: 20, object: thin_tall_box, start: center, seed: 10, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: slim_cylinder, start: center, seed: 11, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: top_heavy_box, start: center, seed: 12, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: glass, start: center, seed: 13, controller: mpc-friction, mu_max: 1.0}
      - {episodes: 20, object: can, start: center, seed: 14, controller: mpc-friction, mu_max: 1.0}
    train: {ensemble: 80, seed: 0}
    grid:
      object: [brick, can, flat_box, glass, offset_cube, puck, slim_cylinder, small_cube, thin_tall_box,
               top_heavy_box]
paper:
  source: "case study 2, fig:household_obj (real robot, 80 trials per object)"
  note: >-
    With 100 demonstrations (20 with each of 5 of the hardest objects of case study 1), CV-MPC
    succeeds in 80 % or more of the trials on every household test object (80 trials each: 60 from
    the centre, 20 from the left); on average peak speed 0.62 m/s, angular speed 0.75 rad/s, tilt
    12.93 deg.
  claims:  # checked on our cells in docs/study.md (cvmpc_ros/evaluation/claims.py); an object's cell is
    # its 60 centre and 20 left episodes pooled, as the paper's 80 trials
    - text: "CV-MPC succeeds in 80 % or more of the 80 trials on every test object, none of them seen in
        training."
      paper: "≥ 80 % on every household object"
      check: {kind: at_least, each: {object: [brick, flat_box, offset_cube, puck, small_cube]}, success: 80}
