description: >-
  CV-MPC ablation: point-wise pessimism (log-sum-exp of the members at every horizon step).
mppi:
  num_particles: 200
  horizon: 20
  gamma: 0.98
  beta: 5.0
  step_size_mean: 0.9
  step_size_cov: 0.1        # adapt the std: large while moving, small for the final approach
  init_std: 1.5             # [rad/s^2] sampling std of the joint accelerations
  min_std: 0.05             # [rad/s^2]
  noise: halton_bspline
  num_knots: 4
  null_act_frac: 0.01
  num_best_keep: 1
rollout: {dt: 0.02, n_uniform: 10, dt_max: 0.1}
goal: {weight: 100.0, terminal_weight: 300.0, level_weight: 2000.0, level_radius: 0.1, rest_weight: 50.0}
joint_limits: {weight: 1000.0, position_margin: 0.1, velocity_fraction: 0.9}
stop: {weight: 100.0, acceleration_fraction: 0.5}
manipulability: {weight: 30.0, threshold: 0.04}
posture: {weight: 0.02}
tray_velocity: {limit_weight: 1000.0, linear_limit: 1.2, angular_limit: 2.0}
value_ensemble:
  model: ""                 # '' = the shipped default (config/models/); a path overrides
  obs: vel_acc_rot          # the observation set this controller expects; a model on another is refused
  kind: value_ensemble
  members: 80               # K: the first K members of the model
  lam: 2.0                  # lambda, the pessimism temperature (paper: 20; see README: on our value
                            #   scale 2 with weight 10 -- the same weight / lambda as 20 / 100 -- was best
                            #   on goal seed 0 and held-out seed 1, scripts/eval-pessimism.sh)
  pessimism: pwp
  weight: 10.0              # Eq. 2 has no lambda prefactor: the term's strength is weight / lambda (5)
  stride: 4                 # V at every 4th horizon step (x 4): a quarter of the ensemble cost, for 50 Hz on 2 CPU cores
  chunk: 128                # states per batched ensemble pass (fastest on this CPU)
