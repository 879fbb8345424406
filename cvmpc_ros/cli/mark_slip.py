"""``cvmpc mark-slip``: the operator's button for demonstrations on the real robot."""

from __future__ import annotations

import argparse
import sys
from typing import IO, Any

KEYS = "Enter: the object slipped (mark it) | p + Enter: the object is placed | q + Enter: quit"


def register(sub: Any) -> None:
    p = sub.add_parser(
        "mark-slip",
        help="the operator's button: mark a slip (Enter) for the demonstrator on the real robot",
        description=(
            "The operator's console for demonstrations on the real robot (demonstrator "
            "source:=operator). Watch the object on the tray; press Enter the moment it slips: "
            "this calls the demonstrator's ~/mark_slip (std_srvs/Trigger), which ends the episode "
            "as a slip and stamps a 'slip' event into the episode's bag ('cvmpc label --source "
            "operator --reaction-delay S' moves it back by your reaction time S). Type p + Enter "
            "when you have put the object on the tray after the arm came home (~/object_placed), "
            "q + Enter or Ctrl-D to quit. --once / --placed make one call and exit (for scripts). "
            "Uses the ROS_DOMAIN_ID of the environment."
        ),
    )
    p.add_argument("--once", action="store_true", help="mark one slip now and exit (exit code 1 if refused)")
    p.add_argument("--placed", action="store_true", help="confirm the object is placed and exit")
    p.add_argument("--service", default="/demonstrator/mark_slip", help="the mark-slip service")
    p.add_argument("--placed-service", default="/demonstrator/object_placed", help="the object-placed service")
    p.add_argument("--timeout", type=float, default=10.0, help="[s] wait for the services (default 10)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, stdin: IO[str] | None = None) -> int:
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.nodes.operator_console import operator_console

    if args.once and args.placed:
        raise InputError("give --once or --placed, not both")
    if not args.timeout > 0.0:
        raise InputError(f"--timeout must be > 0 s, got {args.timeout}")
    services = {"slip": args.service, "placed": args.placed_service}
    with operator_console(services) as console:
        if args.once or args.placed:
            which = "slip" if args.once else "placed"
            console.wait([which], args.timeout)
            ok, msg, dt = console.press(which)
            print(f"{services[which]}: {'ok' if ok else 'refused'}: {msg} ({dt * 1e3:.0f} ms)")
            return 0 if ok else 1
        console.wait(["slip", "placed"], args.timeout)
        inp = stdin if stdin is not None else sys.stdin
        print(f"cvmpc mark-slip: {KEYS}", flush=True)
        for line in inp:
            key = line.strip().lower()
            if key == "q":
                break
            which = "placed" if key == "p" else "slip"
            ok, msg, dt = console.press(which)
            print(f"{which}: {'ok' if ok else 'refused'}: {msg} ({dt * 1e3:.0f} ms)", flush=True)
    return 0
