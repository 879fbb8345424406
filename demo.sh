#!/usr/bin/env bash
# The main job: a headless run of the robot-waiter simulation that prints what it did.
# Sets up .venv/ on first use. Extra arguments go to `cvmpc sim` (see ./demo.sh --help).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$ROOT/scripts/ensure-venv.sh" 2> >(grep -v "^WARNING: Location" >&2)
cd "$ROOT"
exec "$ROOT/.venv/bin/cvmpc" sim "$@"
