#!/usr/bin/env bash
# The FR3 rows of the README (results/fr3-*.json): mpc-friction and CV-MPC on the FR3 profile, the
# same 60 centre goals as the Panda's (seed 0); CV-MPC with the model trained from FR3
# demonstrations (ROBOT=fr3 scripts/make-default-model.sh -> config/models/cvmpc_cube_fr3).
# About 6 minutes on 2 cores. scripts/results-table.py fr3 prints the table.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
C=".venv/bin/cvmpc"
"$C" eval --robot fr3 --controller mpc-friction --object cube --episodes 60 --seed 0 --workers 2 \
  --json results/fr3-mpc-friction-cube.json
"$C" eval --robot fr3 --controller cvmpc --model config/models/cvmpc_cube_fr3 --object cube --episodes 60 \
  --seed 0 --workers 2 --json results/fr3-cvmpc-cube.json
