#!/usr/bin/env bash
# The main job: the ROS 2 nodes (sim_bridge, CV-MPC controller, recorder) carry the cube to a
# few goals over real DDS, recorded to MCAP; prints a table per goal and writes out/demo/demo.png.
# Sets up .venv/ on first use. Extra arguments go to `cvmpc demo` (see ./demo.sh --help).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$ROOT/scripts/ensure-venv.sh" 2> >(grep -v "^WARNING: Location" >&2)
cd "$ROOT"
exec "$ROOT/.venv/bin/cvmpc" demo "$@"
