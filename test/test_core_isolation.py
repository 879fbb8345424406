"""The core imports neither rclpy nor MuJoCo: it must run on a real robot with only torch + Pinocchio."""

from __future__ import annotations

import subprocess
import sys

CORE_MODULES = [
    "cvmpc_ros.robot.kinematics",
    "cvmpc_ros.robot.model",
    "cvmpc_ros.objects",
    "cvmpc_ros.cli.main",
    "cvmpc_ros.control.factory",
    "cvmpc_ros.control.loop",
    "cvmpc_ros.control.costs.value_ensemble",
    "cvmpc_ros.learning.training",
    "cvmpc_ros.learning.model_io",
    "cvmpc_ros.bags.reader",
    "cvmpc_ros.bags.episodes",
]


def test_core_does_not_import_rclpy_or_mujoco() -> None:
    code = (
        "import sys, importlib\n"
        f"for m in {CORE_MODULES!r}:\n"
        "    importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'mujoco'))\n"
        "print(','.join(bad))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"core imported: {r.stdout.strip()}"
