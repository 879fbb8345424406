#!/usr/bin/env bash
# ISP vs PWP at a sharper pessimism (lambda 2; the paper default 20 leaves V / lambda so small that
# the two estimates nearly coincide): 60 episodes each, seed 0 -> results/pessimism-*.json
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
LAM="${1:-2}"
for c in cvmpc cvmpc-pwp; do
  .venv/bin/cvmpc eval --controller "$c" --object cube --episodes 60 --seed 0 --workers 2 --lam "$LAM" \
    --json "results/pessimism-$c-lam$LAM.json"
done
