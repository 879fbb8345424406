"""``cvmpc sim``: a short headless run of the waiter simulation that prints what it did."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cvmpc_ros.cli.robot_option import add_robot_argument


def register(sub: Any) -> None:
    p = sub.add_parser(
        "sim",
        help="the same waiter run in-process (lockstep simulator, no ROS)",
        description=(
            "Build the MuJoCo waiter scene for OBJECT, drive the robot (--robot) with CONTROLLER to a few "
            "random goals in the lockstep simulator (1 kHz physics, 50 Hz MPC), print a line per "
            "goal (reached, slip, time, max tilt, max speed) and write a PNG of the run."
        ),
    )
    p.add_argument("--controller", default="mpc-friction", help="name in config/controllers/ or a YAML path")
    p.add_argument("--object", default="cube", help="object name in config/objects/ or a YAML path")
    p.add_argument("--goals", type=int, default=3, help="how many random goals")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start", choices=("center", "left"), default="center")
    p.add_argument("--tracking", choices=("computed_torque", "franka_pid"), default=None,
                   help="how the simulated arm tracks the trajectory (default: config/sim.yaml)")
    p.add_argument("--plot", type=Path, default=Path("out/sim.png"), help="PNG of the run")
    add_robot_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    import torch

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.evaluation.episode import run_episode
    from cvmpc_ros.evaluation.plots import plot_episodes
    from cvmpc_ros.evaluation.runner import EvalConfig, episode_goals
    from cvmpc_ros.objects import load_object
    from cvmpc_ros.robot.model import build_robot_model
    from sim_bridge.simulator import Simulator

    if args.goals < 1:
        raise InputError("--goals must be >= 1")
    torch.set_num_threads(1)
    obj = load_object(args.object)
    robot = build_robot_model(args.robot)
    ctrl = make_controller(args.controller, obj, panda=robot)
    sim = Simulator(obj, robot=robot.config, tracking=args.tracking)
    goals = episode_goals(EvalConfig(controller=args.controller, object=args.object, episodes=args.goals,
                                     seed=args.seed, start=args.start, robot=str(args.robot)))
    print(f"waiter simulation ({robot.config.name}): {obj.name} ({obj.shape} {obj.size} m, {obj.mass} kg, mu {obj.mu}) "
          f"carried by '{args.controller}' (N={ctrl.spec.mppi.num_particles}, H={ctrl.spec.mppi.horizon}) "
          f"from the '{args.start}' start; MuJoCo at 1 kHz, MPC at {1 / ctrl.dt:.0f} Hz (lockstep)")
    print(f"{'goal [m]':<22} {'result':<8} {'slip[mm]':>8} {'time[s]':>7} {'tilt[deg]':>9} "
          f"{'|v|max':>7} {'step[ms]':>8}")
    results = []
    t0 = time.perf_counter()
    for i, g in enumerate(goals):
        r = run_episode(ctrl, sim, obj, g, start=args.start, seed=args.seed * 1000 + i, keep_trace=True)
        results.append(r)
        status = "success" if r.success else r.failure
        print(f"{g.round(3).tolist()!s:<22} {status:<8} {r.slip_m * 1e3:8.1f} {r.time_s:7.2f} "
              f"{r.alpha_max_deg:9.1f} {r.v_max:7.2f} {r.step_ms:8.1f}")
    n_ok = sum(r.success for r in results)
    print(f"{n_ok}/{len(results)} goals reached without slip in {time.perf_counter() - t0:.1f} s wall time")
    print(f"wrote {plot_episodes(results, args.plot, f'{args.controller} carrying {obj.name}')}")
    return 0
