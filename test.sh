#!/usr/bin/env bash
# Run the whole test suite (lint, types, unit, physics, colcon build, real-DDS integration).
# Sets up .venv/ on first use. Extra arguments go to pytest, e.g. ./test.sh -k kinematics
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$ROOT/scripts/ensure-venv.sh" 2> >(grep -v "^WARNING: Location" >&2)
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m pytest -q "$@"
