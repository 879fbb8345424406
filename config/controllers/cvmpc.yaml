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
                            #   on goal seed 0 and held-out seed 1 in session 9, scripts/eval-pessimism.sh)
  pessimism: isp
  weight: 20.0              # Eq. 2 has no lambda prefactor: the term's strength is weight / lambda (10); 20
                            #   against 10 held the left start on the faster approach (goal seed 3, not judged:
                            #   96.7 against 86.7 %; docs/agile-motion.md, session 12)
  stride: 1                 # V at every horizon step, as Eq. 2 sums it: with one MPPI iteration the step
                            #   takes 16 ms on 2 CPU cores (cvmpc bench), inside the 20 ms budget
  chunk: 0                  # auto tiles of members x states sized for the L2 cache
  threads: 2                # the ensemble pass on two single-threaded workers (the node runs torch on one)
# told one bound about its object: the tilt it tolerates at rest (the cube's static friction angle is
# atan 0.3 = 16.7 deg; 14 keeps a margin). Without it the value ensemble let the tray tilt to 23 deg on
# the left start's long moves (10 of 60 slipped); with it 12/12 left-start and 20/20 centre goals of
# the harness succeed, at most 12 deg (docs/agile-motion.md, session 7). Another object: its own limit.
orientation: {limit_weight: 100.0, tilt_limit: 14.0}
# one MPPI iteration per period: the value pass at every step is what the period can afford, and it is
# what the node runs in real time anyway (its step budget cut the second iteration on most periods,
# docs/results.md, session 11); lockstep and real time now run the same optimizer
mppi: {iterations: 1}
# the tray's speed held under 0.7 m/s (the demonstrators' 1.2) on the faster approach profile of session 12:
# from the left start 95 % with it, 88 % without (session 11's probes at weight 20; docs/agile-motion.md)
tray_velocity: {linear_limit: 0.7}
