#!/usr/bin/env bash
# Regenerate results/{cvmpc,cvmpc-pwp,mpc-learned-cost}-cube.json/png: CV-MPC (ISP), its PWP
# ablation and the learned one-step-cost baseline with the shipped models, 60 episodes, seed 0.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
for c in cvmpc cvmpc-pwp mpc-learned-cost; do
  .venv/bin/cvmpc eval --controller "$c" --object cube --episodes 60 --seed 0 --workers 2 \
    --json "results/$c-cube.json" --plot "results/$c-cube.png"
done
# CV-MPC with the value term all but off: the learned values are what keep the cube on the tray
.venv/bin/cvmpc eval --controller cvmpc --object cube --episodes 60 --seed 0 --workers 2 --weight 0.001 \
  --json results/cvmpc-weight0.001-cube.json
