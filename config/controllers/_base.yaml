# What every shipped controller shares: each of them says `base: _base` (or extends one that does)
# and holds only its differences. Not a controller itself (a leading '_' hides it from the list).
# A cost term is on when its section is present (`enabled: false` turns it off); see
# cvmpc_ros/control/spec.py for the rules.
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
  iterations: 2             # two MPPI iterations per period: the final settle (docs/agile-motion.md)
  guide_particles: 4        # braking sequences proposed by the rollout: the stop the Gaussian rarely draws (docs/agile-motion.md)
# near the goal one guide is the approach itself, a resolved-rate motion along the goal cost's profile on
# a level tray, dropped where its own rollout makes no progress, nears a joint limit or the motion bounds
# (cvmpc_ros/control/approach_guide.py; docs/agile-motion.md, sessions 8, 9 and 12)
approach_guide: {radius: 0.15, acceleration: 2.5, level_time_constant: 0.2, self_motion_time_constant: 0.2,
                 joint_margin: 0.2}
rollout: {dt: 0.02, n_uniform: 10, dt_max: 0.1}
# the goal: distance, a level tray at rest near it, and the approach profile (cvmpc_ros/control/costs/goal.py):
# v_ref = min(1.0 m/s, sqrt(2 * 2.5 m/s^2 * d), d / 0.15 s) toward the goal, its error priced pseudo-Huber
# (quadratic below 0.15 m/s, linear above); 2.5 m/s^2 is below the cube's mu g = 2.9 m/s^2 (session 12
# raised it from 1.5 m/s^2 and 0.7 m/s for the peak speed; docs/agile-motion.md)
goal: {weight: 100.0, terminal_weight: 300.0, level_weight: 2000.0, level_radius: 0.1, rest_weight: 50.0,
       approach_weight: 300.0, approach_acceleration: 2.5, approach_speed: 1.0, approach_time_constant: 0.15,
       approach_radius: 0.5, approach_huber: 0.15}
joint_limits: {weight: 1000.0, position_margin: 0.1, velocity_fraction: 0.9}
stop: {weight: 100.0, acceleration_fraction: 0.5}
manipulability: {weight: 30.0, threshold: 0.04}
# the pull towards the centre start's configuration: at 0.02 goal sequences let the arm drift to another
# IK branch (shoulder pitched forward, elbow and wrist 0.1 rad from their limits) where a goal near the
# base was not reached in 10 s; 1.0 keeps it (docs/agile-motion.md, session 9)
posture: {weight: 1.0}
tray_velocity: {limit_weight: 1000.0, linear_limit: 1.2, angular_limit: 2.0}   # the Cartesian speed limits
