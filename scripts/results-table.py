#!/usr/bin/env python3
"""Print the README's results table (markdown) from results/*-cube.json (written by cvmpc eval)."""

import json
import sys
from pathlib import Path

ORDER = ["mpc-friction", "cvmpc", "cvmpc-pwp", "mpc-learned-cost", "mpc-biased", "mpc-orientation", "mpc-goal"]
root = Path(__file__).resolve().parent.parent / "results"
print("| controller | success % | α_max [deg] | ‖v‖_max [m/s] | ‖ω‖_max [rad/s] | time to goal [s] | failures |")
print("|---|---|---|---|---|---|---|")
for name in ORDER:
    f = root / f"{name}-cube.json"
    if not f.is_file():
        continue
    r = json.loads(f.read_text())
    m = r["metrics"]

    def ms(k: str, m: dict = m) -> str:  # type: ignore[type-arg]
        return f"{m[k]['mean']:.2f} ± {m[k]['sem']:.2f}"

    fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"
    print(f"| `{name}` | {100 * r['success_rate']:.1f} | {ms('alpha_max_deg')} | {ms('v_max')} | {ms('omega_max')} "
          f"| {ms('time_s')} | {fails} |", file=sys.stdout)
