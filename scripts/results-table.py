#!/usr/bin/env python3
"""Print the README's result tables (markdown) from the eval JSONs in results/ (written by cvmpc eval):

    scripts/results-table.py            # all tables
    scripts/results-table.py main       # one of: main, franka_pid, heldout, left, pessimism, realtime, fr3,
                                        # sequence
"""

import json
import math
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

ORDER = ["mpc-friction", "cvmpc", "cvmpc-pwp", "mpc-learned-cost", "mpc-biased", "mpc-orientation", "mpc-goal"]
root = Path(__file__).resolve().parent.parent / "results"


def load(path: Path) -> dict | None:  # type: ignore[type-arg]
    return json.loads(path.read_text()) if path.is_file() else None


def present(runs: Iterable[tuple[T, Path]]) -> Iterator[tuple[T, dict]]:  # type: ignore[type-arg]
    """(key, result) of the runs whose JSON exists (a table shows what has been run)."""
    for key, path in runs:
        r = load(path)
        if r is not None:
            yield key, r


def ms(m: dict, k: str) -> str:  # type: ignore[type-arg]
    return "-" if math.isnan(m[k]["mean"]) else f"{m[k]['mean']:.2f} ± {m[k]['sem']:.2f}"


def fails(r: dict) -> str:  # type: ignore[type-arg]
    return ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"


def distribution(r: dict) -> dict:  # type: ignore[type-arg]
    """The run's medians and tails (cvmpc_ros.evaluation.metrics.distribution): the JSON's own, or
    computed from its episodes for one written before they existed (needs the package: the venv)."""
    if "distribution" in r:
        return r["distribution"]  # type: ignore[no-any-return]
    try:
        sys.path.insert(0, str(root.parent))
        from cvmpc_ros.evaluation.runner import summary_distribution
    except ImportError:
        return {}
    return summary_distribution(r)


def num(d: dict, k: str, digits: int = 2) -> str:  # type: ignore[type-arg]
    x = d.get(k, math.nan)
    return "-" if x is None or math.isnan(x) else f"{x:.{digits}f}"


def metrics_table(folder: Path) -> None:
    """The paper's metrics (mean ± sem over successful episodes), then the time to goal's median and
    95th percentile, the median of time / t_min (the goal's friction-limited minimum time: rest to
    rest on the straight line, |a| <= mu g with the object's true mu) and the peak speed's median /
    max, all over successful episodes."""
    print("| controller | success % | α_max [deg] | ‖v‖_max [m/s] | ‖ω‖_max [rad/s] | time to goal [s] | failures "
          "| time median [s] | time p95 [s] | time / t_min | peak ‖v‖ median / max [m/s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in present((n, folder / f"{n}-cube.json") for n in ORDER):
        m, q = r["metrics"], distribution(r)
        print(f"| `{name}` | {100 * r['success_rate']:.1f} | {ms(m, 'alpha_max_deg')} | {ms(m, 'v_max')} "
              f"| {ms(m, 'omega_max')} | {ms(m, 'time_s')} | {fails(r)} | {num(q, 'time_s_median')} "
              f"| {num(q, 'time_s_p95')} | {num(q, 'time_ratio_median')} "
              f"| {num(q, 'v_max_median')} / {num(q, 'v_max_max')} |")


def heldout() -> None:
    rows = [("mpc-friction", "`mpc-friction`"), ("cvmpc-lam2-w20", "`cvmpc` (λ 2, weight 20, shipped)"),
            ("cvmpc-pwp-lam2-w20", "`cvmpc-pwp` (λ 2, weight 20)"), ("cvmpc-lam20-w200", "`cvmpc` (λ 20, weight 200)")]
    print("| controller (seed 1) | success % | failures | ‖v‖_max [m/s] | time to goal [s] | time median / p95 [s] "
          "| time / t_min | peak ‖v‖ median / max [m/s] |")
    print("|---|---|---|---|---|---|---|---|")
    for label, r in present((label, root / f"heldout-seed1-{key}-cube.json") for key, label in rows):
        m, q = r["metrics"], distribution(r)
        print(f"| {label} | {100 * r['success_rate']:.1f} | {fails(r)} | {m['v_max']['mean']:.2f} "
              f"| {m['time_s']['mean']:.2f} | {num(q, 'time_s_median')} / {num(q, 'time_s_p95')} "
              f"| {num(q, 'time_ratio_median')} | {num(q, 'v_max_median')} / {num(q, 'v_max_max')} |")


def left() -> None:
    """The 'left' start (scripts/eval-left.sh): success, time, peak speed and the largest tilt of any
    episode (the cube's static friction angle is atan 0.3 = 16.7 deg)."""
    print("| controller (start `left`) | success % | time to goal median / p95 [s] | time / t_min | "
          "peak ‖v‖ median [m/s] | α_max max [deg] | failures |")
    print("|---|---|---|---|---|---|---|")
    for name, r in present((n, root / f"left-{n}-cube.json") for n in ("mpc-friction", "cvmpc")):
        q = distribution(r)
        tilt = max(e["alpha_max_deg"] for e in r["episodes"])
        print(f"| `{name}` | {100 * r['success_rate']:.1f} | {num(q, 'time_s_median')} / {num(q, 'time_s_p95')} "
              f"| {num(q, 'time_ratio_median')} | {num(q, 'v_max_median')} | {tilt:.1f} | {fails(r)} |")


def fr3() -> None:
    """The FR3 profile beside the Panda (scripts/eval-fr3.sh): the same 60 centre goals, seed 0; CV-MPC on
    the FR3 with the model trained from FR3 demonstrations (config/models/cvmpc_cube_fr3)."""
    print("| robot | controller | success % | failures | α_max [deg] | time to goal median / p95 [s] | time / t_min "
          "| peak ‖v‖ median [m/s] |")
    print("|---|---|---|---|---|---|---|---|")
    runs = (((robot, name), root / f"{prefix}{name}-cube.json")
            for robot, prefix in (("Panda", ""), ("FR3", "fr3-")) for name in ("mpc-friction", "cvmpc"))
    for (robot, name), r in present(runs):
        m, q = r["metrics"], distribution(r)
        print(f"| {robot} | `{name}` | {100 * r['success_rate']:.1f} | {fails(r)} | {ms(m, 'alpha_max_deg')} "
              f"| {num(q, 'time_s_median')} / {num(q, 'time_s_p95')} | {num(q, 'time_ratio_median')} "
              f"| {num(q, 'v_max_median')} |")


def mcnemar(a: list[bool], b: list[bool]) -> tuple[int, int, float]:
    """The discordant goals of two paired success vectors and their exact two-sided McNemar p-value
    (the package's ``mcnemar_exact``): (A only, B only, p)."""
    sys.path.insert(0, str(root.parent))
    from cvmpc_ros.evaluation.stats import mcnemar_exact

    c = mcnemar_exact(a, b)
    return c.only_a, c.only_b, c.p_value


def pessimism() -> None:
    print("| λ | weight | weight / λ | ISP % | PWP % | ISP-only : PWP-only | p |")
    print("|---|---|---|---|---|---|---|")
    for lam, w in (("20", "200"), ("5", "50"), ("2", "20"), ("0.5", "5"), ("2", "100"), ("5", "400"), ("2", "1000")):
        isp = load(root / f"pessimism-cvmpc-lam{lam}-w{w}.json")
        pwp = load(root / f"pessimism-cvmpc-pwp-lam{lam}-w{w}.json")
        if isp is None or pwp is None:
            continue
        only_a, only_b, p = mcnemar([e["success"] for e in isp["episodes"]], [e["success"] for e in pwp["episodes"]])
        ratio = float(w) / float(lam)
        print(f"| {lam} | {w} | {ratio:g} | {100 * isp['success_rate']:.1f} | {100 * pwp['success_rate']:.1f} "
              f"| {only_a} : {only_b} | {'–' if only_a + only_b == 0 else f'{p:.2g}'} |")


def realtime() -> None:
    runs = [("`mpc-friction`", "bench_realtime.json"), ("`mpc-friction`, relay", "bench_realtime_relay.json"),
            ("`cvmpc`", "bench_realtime_cvmpc.json"), ("`cvmpc`, relay", "bench_realtime_cvmpc_relay.json")]
    print("| run (10 goals; seed 0 unless said) | reached: real time / lockstep | goals with slip within 2 mm of "
          "lockstep | largest goal slip: real time / lockstep | first goal the cube slid > 2 cm: real time / lockstep "
          "| p95 period | > 22 ms | max period "
          "| rejected | MPC step median / p95 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, r in present((name, root / file) for name, file in runs):
        pairs = [(g["realtime"]["slip_mm"], g["lockstep"]["slip_m"] * 1e3) for g in r["goals"]]
        within = sum(abs(a - b) <= 2.0 for a, b in pairs)
        lost = [next((str(i + 1) for i, p in enumerate(pairs) if p[j] > 20.0), "none") for j in (0, 1)]
        per = r["periods"]
        worst = [max(p[j] for p in pairs) for j in (0, 1)]
        print(f"| {name} | {r['reached_realtime']} / {r['reached_lockstep']} | {within} / {len(pairs)} "
              f"| {worst[0]:.1f} / {worst[1]:.1f} mm | {lost[0]} / {lost[1]} | {per['p95_ms']:.2f} ms "
              f"| {100 * per['share_over_limit']:.1f} % "
              f"| {per['max_ms']:.0f} ms | {r['bridge'].get('rejected', '?')} "
              f"| {r['controller_step_ms_median']:.1f} / {r['controller_step_ms_p95']:.1f} ms"
              + (" (CPU shared: other processes " f"{r['cpu_share'].get('other_processes', 0.0):.2f} cores)"
                 if r.get("machine_shared") else "") + " |")


def sequence() -> None:
    """Goal sequences (scripts/eval-sequence.sh, cvmpc eval --sequence): every goal from wherever the
    previous one left the arm, one reset per sequence; a row per results/sequence-*.json (the shipped
    controllers in ORDER, then any other by name), statistics over all goals of all sequences."""
    print("| controller | goals (sequences of) | success % | time to goal median / p95 [s] | time / t_min "
          "| failures |")
    print("|---|---|---|---|---|---|")
    runs = [r for r in (load(p) for p in sorted(root.glob("sequence-*.json"))) if r is not None]
    runs.sort(key=lambda r: (ORDER.index(r["controller"]) if r["controller"] in ORDER else len(ORDER),
                             str(r["controller"]), str(r["object"])))
    for r in runs:
        q = distribution(r)
        obj = "" if r["object"] == "cube" else f" ({r['object']})"
        print(f"| `{r['controller']}`{obj} | {r['n_episodes']} ({r['sequence_length']}) "
              f"| {100 * r['success_rate']:.1f} | {num(q, 'time_s_median')} / {num(q, 'time_s_p95')} "
              f"| {num(q, 'time_ratio_median')} | {fails(r)} |")


TABLES = {"main": lambda: metrics_table(root), "franka_pid": lambda: metrics_table(root / "franka_pid"),
          "heldout": heldout, "left": left, "pessimism": pessimism, "realtime": realtime, "fr3": fr3,
          "sequence": sequence}

if __name__ == "__main__":
    for name in sys.argv[1:] or list(TABLES):
        if name not in TABLES:
            sys.exit(f"unknown table '{name}'; one of {', '.join(TABLES)}")
        print(f"\n{name}:\n")
        TABLES[name]()
