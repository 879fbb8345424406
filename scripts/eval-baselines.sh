#!/usr/bin/env bash
# Regenerate results/*.json and results/*.png: the MPC baselines on the paper cube,
# 60 episodes each, seed 0 (the figures quoted in README.md).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
for c in mpc-friction mpc-goal mpc-biased mpc-orientation; do
  .venv/bin/cvmpc eval --controller "$c" --object cube --episodes 60 --seed 0 --workers 2 \
    --json "results/$c-cube.json" --plot "results/$c-cube.png"
done
