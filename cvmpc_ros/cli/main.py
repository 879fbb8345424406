"""``cvmpc`` — one command, one subcommand per job.

Each subcommand lives in its own module under :mod:`cvmpc_ros.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``. A
:class:`~cvmpc_ros.errors.CvmpcError` (bad input) is printed as one line on stderr with exit
code 2 — never a traceback for a user mistake.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from cvmpc_ros import __version__
from cvmpc_ros.errors import CvmpcError

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMANDS = (
    "demo", "sim", "scene", "eval", "collect", "label", "mark_slip", "train", "value_plot",
    "bag", "bench", "bench_realtime", "sweep", "study",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cvmpc",
        description=(
            "Conservative Value MPC for the robot-waiter task on a Franka arm (Panda or FR3). "
            "Run 'cvmpc SUBCOMMAND --help' for each job's options."
        ),
    )
    parser.add_argument("--version", action="version", version=f"cvmpc_ros {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"cvmpc_ros.cli.{name}")
        except ModuleNotFoundError as exc:  # a subcommand whose module is not written yet
            if exc.name != f"cvmpc_ros.cli.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CvmpcError as exc:
        print(f"cvmpc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cvmpc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
