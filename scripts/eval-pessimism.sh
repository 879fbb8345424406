#!/usr/bin/env bash
# ISP vs PWP (the paper's pessimism ablation) at lambda 20, 5, 2 (and 0.5), 60 episodes each, seed 0,
# one eval at a time -> results/pessimism-<controller>-lam<L>-w<W>.json
#
# Eq. 2 has no lambda prefactor: G_pess = log sum_i exp(G_i / lambda) ~ mean_i G_i / lambda + log K
# for a large lambda (and ~ max_i G_i / lambda for a small one), so the term's effective weight on
# the return is weight / lambda. Two grids:
#   - weight / lambda = 10 (weight 200, 50, 20, 5 at lambda 20, 5, 2, 0.5): the term's strength as
#     at the shipped default (20 at 2, session 12), only the pessimism changes -- the controlled
#     ablation;
#   - weight * lambda = 2000 (weight 400, 1000 at lambda 5, 2): weight / lambda 80, 500, a much
#     heavier value term at the smaller lambdas;
#   - and lambda 2 at the config's weight 100 (weight / lambda 50), the setting of the earlier
#     lambda-2 runs (which used stride 2).
# SKIP_EXISTING=1 keeps the JSON files already there (to finish an interrupted run).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
for lw in 20:200 5:50 2:20 0.5:5 5:400 2:1000 2:100; do
  lam="${lw%%:*}" w="${lw##*:}"
  for c in cvmpc cvmpc-pwp; do
    out="results/pessimism-$c-lam$lam-w$w.json"
    if [[ "${SKIP_EXISTING:-0}" == 1 && -f "$out" ]]; then echo "keeping $out"; continue; fi
    .venv/bin/cvmpc eval --controller "$c" --object cube --episodes 60 --seed 0 --workers 2 \
      --lam "$lam" --weight "$w" --json "$out"
  done
done
