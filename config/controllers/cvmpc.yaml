description: >-
  Conservative Value MPC (paper Eq. 2, initial-state pessimism): the STORM-style MPC of the baselines with no object model, plus the pessimistic return of a value ensemble learned from demonstrations.
base: _base
value_ensemble:
  model: ""                 # empty: the shipped default (config/models/cvmpc_cube); a path overrides
  obs: vel_acc_rot          # the observation set this controller expects; a model on another is refused
  kind: value_ensemble
  members: 80               # K: the first K members of the model
  lam: 2.0                  # lambda, the pessimism temperature (paper: 20; see README: on our value
                            #   scale 2 with weight 10 -- the same weight / lambda as 20 / 100 -- was best
                            #   on goal seed 0 and held-out seed 1, scripts/eval-pessimism.sh)
  pessimism: isp
  weight: 10.0              # Eq. 2 has no lambda prefactor: the term's strength is weight / lambda (5)
  stride: 2                 # V at every 2nd horizon step (x 2): with two MPPI iterations per period the step
                            #   at stride 1 takes 29 ms on 2 CPU cores, over the 20 ms budget (docs/agile-motion.md)
  chunk: 0                  # auto tiles of members x states sized for the L2 cache
  threads: 2                # the ensemble pass on two single-threaded workers (the node runs torch on one)
# told one bound about its object: the tilt it tolerates at rest (the cube's static friction angle is
# atan 0.3 = 16.7 deg; 14 keeps a margin). Without it the value ensemble let the tray tilt to 23 deg on
# the left start's long moves (10 of 60 slipped); with it 12/12 left-start and 20/20 centre goals of
# the harness succeed, at most 12 deg (docs/agile-motion.md, session 7). Another object: its own limit.
orientation: {limit_weight: 100.0, tilt_limit: 14.0}
