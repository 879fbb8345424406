#!/usr/bin/env bash
# The main results again with franka_ros2's own tracking (fr3_arm_controller: an effort PID on the
# joint error, gravity compensated by the robot) instead of the ideal computed-torque loop:
# 60 episodes, seed 0 -> results/franka_pid/<controller>-cube.json
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
mkdir -p results/franka_pid
for c in mpc-friction cvmpc cvmpc-pwp mpc-learned-cost mpc-biased mpc-orientation mpc-goal; do
  .venv/bin/cvmpc eval --controller "$c" --object cube --episodes 60 --seed 0 --workers 2 \
    --tracking franka_pid --json "results/franka_pid/$c-cube.json"
done
