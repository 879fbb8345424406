#!/usr/bin/env bash
# Goal sequences (cvmpc eval --sequence): 40 goals from the centre start as 4 sequences of 10, each
# after one reset and every goal from wherever the previous one left the arm (seed 0; sequence k's
# goals and MPC noise from seed 0 * 100003 + k), the demonstrator and CV-MPC on the paper cube;
# results/sequence-*-cube.json, printed by scripts/results-table.py sequence. Finds the states a
# controller gets trapped in that never occur from the start configuration.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
for c in mpc-friction cvmpc; do
  .venv/bin/cvmpc eval --controller "$c" --object cube --start center --sequence 10 --episodes 40 --seed 0 \
    --workers 2 --json "results/sequence-$c-cube.json"
done
