"""``cvmpc eval``: run a controller for N episodes in the lockstep simulator; the paper's metrics."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from cvmpc_ros.cli.robot_option import add_robot_argument


def register(sub: Any) -> None:
    p = sub.add_parser(
        "eval",
        help="evaluate a controller on random goals in the lockstep simulator",
        description=(
            "Run CONTROLLER for --episodes episodes to random goals in the workspace box "
            "(config/workspace.yaml, goals drawn from --seed) and report the paper's metrics: "
            "success rate, and over successful episodes the max tilt, max ||v|| and max ||w|| "
            "as mean +- standard error, plus slip, time to goal and MPC step time; and the time to "
            "goal against the goal's friction-limited minimum time t_min = 2 sqrt(d / (mu g)) (rest "
            "to rest on the straight line of length d from the tray's start, level tray, the "
            "simulated object's true mu): median and 95th percentile of the time, median time / "
            "t_min, median and max peak speed, over the successful episodes. A line per episode as "
            "it finishes. An episode succeeds when the tray is within 2 cm of the goal with "
            "||[v; w]|| < 0.02 and the object slipped < 2 cm (and did not tip or fall). With "
            "--sequence M the goals come in sequences of M, one after another from one reset (each goal "
            "judged as an episode, its slip and t_min from where the object and the tray were at the "
            "goal's start)."
        ),
    )
    p.add_argument("--controller", required=True, help="name in config/controllers/ or a YAML path")
    p.add_argument("--object", default="cube", help="object name in config/objects/ or a YAML path")
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--seed", type=int, default=0, help="seeds the goals and the MPC noise")
    p.add_argument("--start", choices=("center", "left"), default="center",
                   help="start region; 'left' sends goals to the right half (paper case study 2)")
    p.add_argument("--time-limit", type=float, default=8.0, help="[s] per episode")
    p.add_argument("--mu", type=float, default=None, help="the controller's nominal mu (biased model)")
    p.add_argument("--model", default=None, help="CV-MPC: model directory (default: the shipped model)")
    p.add_argument("--lam", type=float, default=None, help="CV-MPC: pessimism lambda (paper: 20)")
    p.add_argument("--members", type=int, default=None, help="CV-MPC: use the first K ensemble members")
    p.add_argument("--weight", type=float, default=None,
                   help="CV-MPC: weight of the value-ensemble term (> 0; its effective weight is about "
                        "weight / lambda, so keep weight * lambda fixed to vary only the pessimism)")
    p.add_argument("--tracking", choices=("computed_torque", "franka_pid"), default=None,
                   help="how the simulated arm tracks the trajectory: the ideal computed-torque loop, or "
                        "franka_ros2's effort PID of fr3_arm_controller (default: config/sim.yaml)")
    p.add_argument("--no-motion-bounds", dest="motion_bounds", action="store_false",
                   help="run the controller loop without the controller node's motion bounds (default: with "
                        "them, as the ROS controller runs: every sent knot in the workspace box + 3 cm and "
                        "above the table, the braking tail kept within them)")
    p.add_argument("--sequence", type=int, default=None, metavar="M",
                   help="goal sequences instead of episodes: the --episodes goals as ceil(episodes / M) "
                        "sequences of M goals (M >= 2; the last one shorter where M does not divide), each "
                        "after one reset, every goal from wherever the previous one ended, with --time-limit "
                        "per goal. Sequence k (0, 1, ...) has the seed --seed * 100003 + k: its goals "
                        "(each at least the box's min_distance from the one before, the first from the "
                        "start) and its MPC noise. Metrics over all goals; the JSON's episodes gain "
                        "'sequence' (k) and 'index' (the goal's position in it). Default: off (episodes)")
    p.add_argument("--workers", type=int, default=1, help="processes to spread episodes (or sequences) over")
    p.add_argument("--device", default="cpu", help="torch device for the MPC (cpu, cuda)")
    add_robot_argument(p)
    p.add_argument("--json", type=Path, default=None, help="write the summary and episodes here")
    p.add_argument("--plot", type=Path, default=None, help="PNG of tilt, speed, slip over time")
    p.set_defaults(func=run)


def _fmt(m: dict[str, float], digits: int = 2) -> str:
    if math.isnan(m["mean"]):
        return "-"
    return f"{m['mean']:.{digits}f} ± {m['sem']:.{digits}f}"


def _num(x: float, digits: int = 2) -> str:
    return "-" if math.isnan(x) else f"{x:.{digits}f}"


def episode_line(i: int, r: Any, label: str | None = None) -> str:
    """One finished episode (an :class:`~cvmpc_ros.evaluation.metrics.EpisodeResult`) as a line
    (``label``: what it starts with instead of 'episode  i')."""
    outcome = "ok" if r.success else (r.failure or "failed")
    t = f"{r.time_s:.2f} s" if r.reached else f"- (limit {r.time_s:g} s)"
    head = f"episode {i:3d}" if label is None else label
    return (f"{head}: {outcome:<7} time {t}, t_min {_num(r.t_min_s)} s, ratio {_num(r.time_ratio)}, "
            f"tilt {r.alpha_max_deg:.1f} deg, |v|max {r.v_max:.2f} m/s, slip {r.slip_m * 1e3:.1f} mm")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.evaluation.runner import SEED_STRIDE, EvalConfig, evaluate, evaluate_sequences
    from cvmpc_ros.objects import load_object

    if args.episodes < 1:
        raise InputError("--episodes must be >= 1")
    if args.time_limit <= 0:
        raise InputError("--time-limit must be > 0")
    if args.workers < 1:
        raise InputError("--workers must be >= 1")
    m = args.sequence
    if m is not None:
        if m < 2:
            raise InputError(f"--sequence must be >= 2 (goals per sequence), not {m}")
        if args.seed < 0:
            raise InputError(f"--seed must be >= 0 with --sequence, not {args.seed}")
        if math.ceil(args.episodes / m) > SEED_STRIDE:
            raise InputError(f"--episodes / --sequence must be at most {SEED_STRIDE} sequences")
    # Fail fast on a bad name/object/config, before any worker starts.
    obj = load_object(args.object)
    make_controller(args.controller, obj, mu=args.mu, model=args.model, lam=args.lam, members=args.members,
                    weight=args.weight, device=args.device, robot=args.robot)
    cfg = EvalConfig(controller=str(args.controller), object=str(args.object), episodes=args.episodes,
                     seed=args.seed, start=args.start, time_limit=args.time_limit, mu=args.mu,
                     workers=args.workers, device=args.device, model=args.model, lam=args.lam,
                     members=args.members, weight=args.weight, tracking=args.tracking, robot=str(args.robot),
                     motion_bounds=bool(args.motion_bounds))
    bar = tqdm(total=args.episodes, desc=f"eval {args.controller}", unit="ep", file=sys.stderr)
    n_ok = 0

    def progress(i: int, r: Any, label: str | None = None) -> None:
        nonlocal n_ok
        n_ok += int(r.success)
        bar.write(episode_line(i, r, label), file=sys.stdout)
        bar.update(1)
        bar.set_postfix(success=f"{n_ok}/{bar.n}")

    if m is None:
        summary, episodes = evaluate(cfg, progress)
    else:
        summary, episodes = evaluate_sequences(
            cfg, m, lambda k, j, r: progress(k * m + j, r, f"sequence {k:3d} goal {j:2d}"))
    bar.close()
    mt = summary["metrics"]
    rate = summary["success_rate"]
    q = summary["distribution"]
    assert isinstance(mt, dict) and isinstance(rate, float) and isinstance(q, dict)
    rows = [
        ("controller", str(args.controller)), ("robot", str(args.robot)), ("object", f"{obj.name} (mu {obj.mu})"),
        ("episodes", f"{len(episodes)} (seed {args.seed}, start {args.start})" if m is None else
         f"{len(episodes)} goals in sequences of {m} ({math.ceil(len(episodes) / m)}; seed {args.seed}, "
         f"start {args.start})"),
        ("success", f"{100 * rate:.1f} %  failures: {summary['failures'] or '-'}"),
        ("alpha_max [deg]", _fmt(mt["alpha_max_deg"])), ("||v||_max [m/s]", _fmt(mt["v_max"])),
        ("||w||_max [rad/s]", _fmt(mt["omega_max"])), ("time to goal [s]", _fmt(mt["time_s"])),
        ("time median / p95 [s]", f"{_num(q['time_s_median'])} / {_num(q['time_s_p95'])}"),
        ("time / t_min median", f"{_num(q['time_ratio_median'])}  (p95 {_num(q['time_ratio_p95'])}, "
                                f"t_min median {_num(q['t_min_s_median'])} s)"),
        ("peak ||v|| median / max", f"{_num(q['v_max_median'])} / {_num(q['v_max_max'])} m/s"),
        ("slip (all) [mm]", _fmt({k: v * 1e3 for k, v in mt["slip_m"].items()}, 1)),
        ("MPC step [ms]", _fmt(mt["step_ms"], 1)),
    ]
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1))
        print(f"wrote {args.json}")
    if args.plot is not None:
        from cvmpc_ros.evaluation.plots import plot_episodes

        print(f"wrote {plot_episodes(episodes, args.plot, f'{args.controller} on {obj.name}')}")
    return 0
