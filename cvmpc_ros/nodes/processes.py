"""Node executables as subprocesses (no rclpy): how to start one, how to stop a group of them.

Shared by ``cvmpc demo``, ``cvmpc bench-realtime`` and the DDS integration tests.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

#: the node executables (setup.py console scripts) and the module each runs
NODE_MODULES = {
    "sim_bridge": "sim_bridge.node",
    "controller": "cvmpc_ros.nodes.controller_node",
    "recorder": "cvmpc_ros.nodes.recorder_node",
    "replay": "cvmpc_ros.nodes.replay_node",
    "demonstrator": "cvmpc_ros.nodes.demonstrator_node",
    "command_relay": "cvmpc_ros.nodes.relay_node",
}


def node_command(name: str) -> list[str]:
    """The command of node executable ``name``: this interpreter's console script (the venv's
    bin/), else ``python -m`` its module (a source checkout without the scripts installed)."""
    found = shutil.which(name, path=str(Path(sys.executable).parent))
    return [found] if found else [sys.executable, "-m", NODE_MODULES[name]]


def interrupt(procs: Iterable[subprocess.Popen[Any]], timeout: float = 10.0) -> None:
    """Stop the processes still running like Ctrl-C (SIGINT to all, then each gets ``timeout`` s
    to exit), killing those that do not."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=timeout)
