#!/usr/bin/env bash
# Regenerate the shipped default models with the project's own pipeline (fixed seeds):
#   collect 50 demonstrations of the paper cube -> label -> train K = 80 on the 'vel_acc_rot'
#   observation (README, 'CV-MPC': why not 'rot').
# The demonstrator's nominal mu is drawn per episode in [0.3, 0.6] (--mu-max 0.6): sometimes
# over-confident, so the 50 demonstrations hold slips as well as successful transports.
# Writes config/models/cvmpc_cube (value ensemble, controllers 'cvmpc' / 'cvmpc-pwp') and
# config/models/learned_cost_cube (one-step cost ensemble, 'mpc-learned-cost').
# About 4 min collection + 2 x 2 min training on a 2-core CPU.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
"$ROOT/scripts/ensure-venv.sh"
WORK="${1:-$(mktemp -d)}"
C="$ROOT/.venv/bin/cvmpc"
"$C" collect "$WORK/demos" --episodes 50 --object cube --seed 0 --mu-max 0.6 --workers 2
"$C" label "$WORK/demos" -o "$WORK/cube.npz" --force
"$C" train "$WORK/cube.npz" -o config/models/cvmpc_cube --obs vel_acc_rot --ensemble 80 --seed 0 --force
"$C" train "$WORK/cube.npz" -o config/models/learned_cost_cube --obs vel_acc_rot --ensemble 80 --seed 0 \
  --target cost --force
echo "demonstrations and dataset in $WORK"
