"""Ctrl-C ends every node cleanly: exit 0, no traceback, no ERROR line — also mid-episode (recorder,
demonstrator) and mid-motion (controller and bridge driving a goal in real time)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from ros_helpers import domain_id, start_node

from cvmpc_ros.nodes.processes import node_command

REPO = Path(__file__).resolve().parents[1]


def _interrupt(proc: subprocess.Popen[str], name: str) -> str:
    assert proc.poll() is None, f"{name} exited early with {proc.returncode}"
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, f"{name} exited with {proc.returncode}:\n{out[-3000:]}"
    assert "Traceback" not in out and "ERROR" not in out, f"{name}:\n{out[-3000:]}"
    return out


@pytest.mark.ros
def test_every_node_ends_cleanly_on_sigint(tmp_path: Path) -> None:
    """The whole demo graph in real time, a goal being driven and a bag being recorded, then SIGINT
    to each node in turn."""
    dom = domain_id()
    procs = {
        "sim_bridge": start_node([*node_command("sim_bridge")], dom, REPO),
        "controller": start_node([*node_command("controller")], dom, REPO),
        "recorder": start_node([*node_command("recorder"), "--ros-args", "-p", f"output_dir:={tmp_path}"],
                               dom, REPO),
        "command_relay": start_node([*node_command("command_relay")], dom, REPO),
        "demonstrator": start_node([*node_command("demonstrator"), "--ros-args", "-p", "episodes:=3"], dom, REPO),
    }
    try:
        # the demonstrator resets, starts a bag and sends a goal once the graph is up
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not any(tmp_path.rglob("*.mcap")):
            for name, p in procs.items():
                assert p.poll() is None, f"{name} exited with {p.returncode}"
            time.sleep(0.2)
        assert any(tmp_path.rglob("*.mcap")), "no episode started within 60 s"
        time.sleep(1.0)  # mid-episode, the arm moving
        for name in ("demonstrator", "recorder", "command_relay", "controller", "sim_bridge"):
            _interrupt(procs[name], name)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=10)
