"""``cvmpc bench-realtime``: the command-line side of :mod:`cvmpc_ros.nodes.realtime_bench`.

The bench is a DDS participant (it starts the nodes and times their commands), so it lives with
the nodes; this module only declares its arguments.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cvmpc_ros.nodes.realtime_bench import PERIOD_LIMIT_MS  # no rclpy at import


def register(sub: Any) -> None:
    p = sub.add_parser(
        "bench-realtime",
        help="real-time 50 Hz loop of sim_bridge + controller over DDS: command period statistics",
        description=(
            "Run sim_bridge (real time) and the controller node as subprocesses on a private ROS "
            "domain, send a far goal every --goal-every seconds for --seconds, and report the "
            "median / p95 / max period between joint_command arrivals in this process and the "
            f"share of periods above {PERIOD_LIMIT_MS:g} ms (target: p95 <= {PERIOD_LIMIT_MS:g} ms)."
        ),
    )
    p.add_argument("--seconds", type=float, default=60.0, help="measured duration [s] (default 60)")
    p.add_argument("--goal-every", type=float, default=4.0, help="a new far goal every this many seconds")
    p.add_argument("--controller", default="mpc-friction", help="controller name (default mpc-friction)")
    p.add_argument("--object", default="cube", help="object name (default cube)")
    p.add_argument("--torch-threads", type=int, default=1, help="the controller's torch threads")
    p.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: from the process id)")
    p.add_argument("--seed", type=int, default=0, help="goal sequence seed")
    p.add_argument("--startup-timeout", type=float, default=90.0, help="[s] wait for the first command")
    p.add_argument("--pin", choices=("auto", "off"), default="auto",
                   help="auto (default, with >= 2 CPUs): the controller gets the last CPU to itself, "
                        "sim_bridge and this process share the others — as on a robot PC, where the "
                        "robot's own controller is another computer; off: the scheduler decides")
    p.add_argument("--json", type=Path, default=None, help="write the figures here")
    p.set_defaults(func=run)



def run(args: argparse.Namespace) -> int:
    from cvmpc_ros.nodes.realtime_bench import run as run_bench

    return run_bench(args)
