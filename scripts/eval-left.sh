#!/usr/bin/env bash
# The 'left' start (issue 13: a model for the whole workspace): 60 goals on the right half of the box
# (seed 0), the demonstrator and CV-MPC; results/left-*.json. About 10 min on 2 cores.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
for c in mpc-friction cvmpc; do
  .venv/bin/cvmpc eval --controller "$c" --object cube --episodes 60 --seed 0 --start left --workers 2 \
    --json "results/left-$c-cube.json"
done
