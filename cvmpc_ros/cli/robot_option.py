"""The ``--robot`` option of every ``cvmpc`` subcommand that builds a robot."""

from __future__ import annotations

import argparse

#: the profile used when none is named (= :data:`cvmpc_ros.robot.config.DEFAULT_ROBOT`)
DEFAULT_ROBOT = "panda"


def add_robot_argument(p: argparse.ArgumentParser) -> None:
    """``--robot NAME|PATH``: a profile of ``config/robots/`` or a YAML path (default the Panda)."""
    from cvmpc_ros.paths import available_names

    names = ", ".join(available_names("robots")) or "panda, fr3"
    p.add_argument("--robot", default=DEFAULT_ROBOT,
                   help=f"robot profile: a name of config/robots/ ({names}) or a YAML path (default {DEFAULT_ROBOT})")
