description: >-
  CV-MPC ablation: point-wise pessimism (log-sum-exp of the members at every horizon step).
base: cvmpc                 # everything else as CV-MPC
value_ensemble: {pessimism: pwp}
