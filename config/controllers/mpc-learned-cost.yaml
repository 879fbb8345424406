description: >-
  Baseline MPC_learned_cost: an ensemble of learned one-step slip costs in place of the value functions.
base: _base
value_ensemble:
  model: ""                 # '' = the shipped default (config/models/); a path overrides
  obs: vel_acc_rot          # the observation set this controller expects; a model on another is refused
  kind: cost_ensemble
  members: 80               # K: the first K members of the model
  lam: 1.0                  # lambda, the pessimism temperature (paper: 20)
  pessimism: isp
  weight: 100.0
  stride: 2                 # as cvmpc: every 2nd horizon step (x 2), for the 20 ms budget with two MPPI iterations
  chunk: 0                  # auto tiles
  threads: 2                # two single-threaded workers for the ensemble pass
