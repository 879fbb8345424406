#!/usr/bin/env bash
# Held-out goals (seed 1; CV-MPC's weight was chosen on seed 3, lambda on seed 0), 60 episodes
# each, one eval at a time -> results/heldout-seed1-*.json:
#   mpc-friction (the demonstrator); cvmpc and cvmpc-pwp at the shipped lambda 2 / weight 20; cvmpc at
#   the paper's lambda 20 with weight 200 (the same weight / lambda, 10).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
run() {  # run OUT ARGS...
  local out="$1"; shift
  .venv/bin/cvmpc eval --object cube --episodes 60 --seed 1 --workers 2 --json "$out" "$@"
}
run results/heldout-seed1-mpc-friction-cube.json --controller mpc-friction
run results/heldout-seed1-cvmpc-lam2-w20-cube.json --controller cvmpc --lam 2 --weight 20
run results/heldout-seed1-cvmpc-pwp-lam2-w20-cube.json --controller cvmpc-pwp --lam 2 --weight 20
run results/heldout-seed1-cvmpc-lam20-w200-cube.json --controller cvmpc --lam 20 --weight 200
