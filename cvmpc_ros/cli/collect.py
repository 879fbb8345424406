"""``cvmpc collect``: demonstrations in the lockstep simulator, one MCAP bag per episode."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from cvmpc_ros.cli.robot_option import add_robot_argument


def register(sub: Any) -> None:
    p = sub.add_parser(
        "collect",
        help="collect demonstrations (one ROS 2 MCAP bag per episode)",
        description=(
            "Run the demonstrator (mpc-friction: sampling MPC with the object's friction cones) to "
            "--episodes random goals in the lockstep simulator and write one bag per episode into "
            "OUTPUT_DIR, in the recorder node's format (cvmpc_ros/bags/format.py), so 'cvmpc label' "
            "treats simulated and recorded demonstrations alike. A biased demonstrator: --mu 0.6 "
            "(paper: improving over sub-optimal demonstrators). Drive the ROS nodes instead with "
            "the 'demonstrator', 'controller', 'sim_bridge' and 'recorder' executables."
        ),
    )
    p.add_argument("output_dir", type=Path, help="directory for the bags (created; existing bags are kept)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--object", default="cube", help="object name or YAML path")
    p.add_argument("--start", choices=("center", "left"), default="center")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--controller", default="mpc-friction", help="the demonstrator's controller config")
    p.add_argument("--mu", type=float, default=None, help="the demonstrator's nominal mu (default: the true mu)")
    p.add_argument("--mu-max", type=float, default=None,
                   help="draw the nominal mu per episode uniformly in [mu, MU_MAX]: a demonstrator that "
                        "is sometimes over-confident, so the data holds slips as well as successes")
    p.add_argument("--time-limit", type=float, default=8.0, help="[s] per episode")
    p.add_argument("--tracking", choices=("computed_torque", "franka_pid"), default=None,
                   help="how the simulated arm tracks the trajectory (default: config/sim.yaml)")
    p.add_argument("--workers", type=int, default=2)
    add_robot_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cvmpc_ros.demos.collect import CollectConfig, run_collect
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.objects import load_object

    if args.episodes < 1:
        raise InputError("--episodes must be >= 1")
    for name in ("mu", "mu_max"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise InputError(f"--{name.replace('_', '-')} must be > 0")
    load_object(args.object)
    from cvmpc_ros.robot.config import load_robot_config

    load_robot_config(args.robot)  # fail fast on a bad profile
    existing = sorted(args.output_dir.glob("episode_*.mcap")) if args.output_dir.is_dir() else []
    if existing:
        raise InputError(f"{args.output_dir} already holds {len(existing)} episode bags; bags are never "
                         "overwritten — choose a new directory")
    cfg = CollectConfig(tracking=args.tracking, output_dir=args.output_dir, episodes=args.episodes,
                        object=args.object, start=args.start,
                        seed=args.seed, controller=args.controller, mu=args.mu, mu_max=args.mu_max,
                        time_limit=args.time_limit, workers=args.workers, robot=str(args.robot))
    bar = tqdm(total=args.episodes, desc="collect", unit="ep", file=sys.stderr)
    t0 = time.perf_counter()
    n_ok = 0

    def progress(ep: Any) -> None:
        nonlocal n_ok
        n_ok += int(ep.success)
        bar.update(1)
        bar.set_postfix(success=f"{n_ok}/{bar.n}")

    eps = run_collect(cfg, progress)
    bar.close()
    fails: dict[str, int] = {}
    for e in eps:
        if not e.success:
            fails[e.failure] = fails.get(e.failure, 0) + 1
    print(f"collected {len(eps)} episodes into {args.output_dir} in {time.perf_counter() - t0:.1f} s: "
          f"{n_ok} successes, {fails.get('slip', 0)} slips, failures {fails or '-'}; "
          f"{sum(e.n_steps for e in eps)} control steps")
    return 0
