#!/usr/bin/env bash
# Regenerate the shipped default models with the project's own pipeline (fixed seeds):
#   collect 130 demonstrations of the paper cube -> label -> train K = 80 on the 'vel_acc_rot'
#   observation (README, 'CV-MPC': why not 'rot').
# What the demonstrations cover (the whole workspace the start configurations allow):
#   50 from the 'center' start to goals anywhere in the box (seed 0),
#   50 from the 'left' start to goals on the right half: the long moves across the box (seed 1),
#   30 from 'center' by a hasty demonstrator (config/controllers/_demonstrator-hasty.yaml: the goal
#      approach twice as hard), for faster motion and more slips than the shipped one shows (seed 2).
# The demonstrator's nominal mu is drawn per episode in [0.3, 1.0] (--mu-max 1.0): often
# over-confident, so the data holds slips as well as successful transports (Panda: 31 of 130 — 3 of
# the 50 centre moves, 21 of the 50 long moves from 'left', 7 of the 30 hasty ones; FR3: 33).
# Writes config/models/cvmpc_cube (value ensemble, controllers 'cvmpc' / 'cvmpc-pwp') and
# config/models/learned_cost_cube (one-step cost ensemble, 'mpc-learned-cost').
# About 2 min collection + 2 x 1 min training on a 2-core CPU (4 min in all).
# ROBOT=fr3 scripts/make-default-model.sh [WORK]: the same recipe on the FR3 profile, into
# config/models/cvmpc_cube_fr3 and learned_cost_cube_fr3 (`--model` for the cvmpc controllers).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
"$ROOT/scripts/ensure-venv.sh"
WORK="${1:-$(mktemp -d)}"
C="$ROOT/.venv/bin/cvmpc"
ROBOT="${ROBOT:-panda}"
SUFFIX=""
[[ "$ROBOT" != panda ]] && SUFFIX="_$ROBOT"
R=(--robot "$ROBOT")
"$C" collect "$WORK/demos_center" "${R[@]}" --episodes 50 --object cube --seed 0 --mu-max 1.0 --workers 2
"$C" collect "$WORK/demos_left" "${R[@]}" --episodes 50 --object cube --start left --seed 1 --mu-max 1.0 \
  --workers 2
"$C" collect "$WORK/demos_hasty" "${R[@]}" --episodes 30 --object cube --seed 2 --mu-max 1.0 --workers 2 \
  --controller config/controllers/_demonstrator-hasty.yaml
"$C" label "$WORK/demos_center" "$WORK/demos_left" "$WORK/demos_hasty" -o "$WORK/cube.npz" --force
"$C" train "$WORK/cube.npz" -o "config/models/cvmpc_cube$SUFFIX" --obs vel_acc_rot --ensemble 80 --seed 0 --force
"$C" train "$WORK/cube.npz" -o "config/models/learned_cost_cube$SUFFIX" --obs vel_acc_rot --ensemble 80 --seed 0 \
  --target cost --force
echo "demonstrations and dataset in $WORK"
