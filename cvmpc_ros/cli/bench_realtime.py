"""``cvmpc bench-realtime``: the command-line side of :mod:`cvmpc_ros.nodes.realtime_bench`.

The bench is a DDS participant (it starts the nodes and times their commands), so it lives with
the nodes; this module only declares its arguments.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cvmpc_ros.cli.robot_option import add_robot_argument
from cvmpc_ros.evaluation.realtime import PERIOD_LIMIT_MS  # no rclpy at import


def register(sub: Any) -> None:
    p = sub.add_parser(
        "bench-realtime",
        help="real-time sim_bridge + controller over DDS, goal by goal against the lockstep reference",
        description=(
            "Run sim_bridge (real time) and the controller node as subprocesses on a private ROS "
            "domain (with --relay, command_relay between them: the network's delays and losses), "
            "send --goals goals drawn uniformly in the workspace box from --seed (the first at least "
            "the box's min_distance from the start, each next one that far from the previous goal), "
            "each when the previous one is reached (the controller's status 'reached' and the measured "
            "tray at rest at the goal for --settle-steps periods), halted or --goal-timeout seconds "
            "old. Per goal: reached, time and the object's slip during the goal, beside the same goals "
            "run in lockstep in this process (run_goal_sequence) and the difference; the median / p95 "
            "/ max period between the controller's joint_command messages arriving in this process "
            f"(target: p95 <= {PERIOD_LIMIT_MS:g} ms), the controller's step times, the bridge's "
            "JTC counters and the CPU shares. --robot runs both nodes and the lockstep reference on that "
            "robot profile (the goals are drawn from its start)."
        ),
    )
    p.add_argument("--goals", type=int, default=10, help="number of goals (default 10)")
    p.add_argument("--seed", type=int, default=0, help="goal sequence seed (also the relay's delays)")
    p.add_argument("--goal-timeout", type=float, default=10.0,
                   help="[s] the next goal after this long at the latest (also the lockstep time limit per goal)")
    p.add_argument("--settle-steps", type=int, default=5,
                   help="control periods at rest at the goal that count as reached (as cvmpc eval: 5)")
    p.add_argument("--controller", default="mpc-friction", help="controller name (default mpc-friction)")
    p.add_argument("--object", default="cube", help="object name (default cube)")
    add_robot_argument(p)
    p.add_argument("--relay", action="store_true",
                   help="start command_relay between controller and bridge (the controller's joint_command "
                        "remapped to joint_command_in)")
    p.add_argument("--relay-delay", type=float, default=0.008,
                   help="[s] with --relay: the largest random delay of a message (default 0.008)")
    p.add_argument("--relay-drop", type=int, default=5,
                   help="with --relay: drop every n-th message, 0 = none (default 5)")
    p.add_argument("--no-lockstep", action="store_true", help="skip the lockstep reference")
    p.add_argument("--torch-threads", type=int, default=1, help="the controller's torch threads")
    p.add_argument("--step-budget", type=float, default=None,
                   help="[s] the controller's step_budget: an MPPI iteration after a step's first runs only if "
                        "predicted to end within it (0: every iteration, as the lockstep reference; default: "
                        "config/controller.yaml's)")
    p.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: from the process id)")
    p.add_argument("--startup-timeout", type=float, default=90.0, help="[s] wait for the first command")
    p.add_argument("--pin", choices=("auto", "off"), default="auto",
                   help="auto (default, with >= 2 CPUs): the controller gets the last CPU to itself, "
                        "sim_bridge, command_relay and this process share the others — as on a robot PC, "
                        "where the robot's own controller is another computer; off: the scheduler decides")
    p.add_argument("--json", type=Path, default=None, help="write the figures here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cvmpc_ros.nodes.realtime_bench import run as run_bench

    return run_bench(args)
