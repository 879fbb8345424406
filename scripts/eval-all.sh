#!/usr/bin/env bash
# Every result table of the README, one script after the other (about 75 minutes on 2 cores):
# baselines, CV-MPC, held-out goals, the left start, the pessimism study, and the same under
# franka_pid tracking.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
for s in eval-baselines eval-cvmpc eval-heldout eval-left eval-sequence eval-pessimism eval-tracking eval-fr3; do
  echo "== scripts/$s.sh ($(date +%H:%M:%S))"
  "scripts/$s.sh"
done
echo "== done ($(date +%H:%M:%S))"
