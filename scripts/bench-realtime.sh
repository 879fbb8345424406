#!/usr/bin/env bash
# The real-time figures of the README: sim_bridge (real time) + controller over DDS, 10 goals in
# sequence, direct and through command_relay (0-8 ms delay, every 5th message dropped), for the
# demonstrator and CV-MPC, each beside the same goals in lockstep -> results/bench_realtime*.json.
# Run it on an otherwise idle machine (about 8 minutes).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
B=".venv/bin/cvmpc bench-realtime --goals 10 --seed 0"
$B --json results/bench_realtime.json
$B --relay --json results/bench_realtime_relay.json
$B --controller cvmpc --json results/bench_realtime_cvmpc.json
$B --controller cvmpc --relay --json results/bench_realtime_cvmpc_relay.json
