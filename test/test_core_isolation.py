"""The core imports neither rclpy nor MuJoCo: it must run on a real robot with only torch + Pinocchio.

Two checks over every module, so that a lazy import inside a function fails too: an AST walk of
each file's imports (any depth), and importing all the controller-side modules in a fresh
interpreter and looking at what got loaded.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "cvmpc_ros"
#: ROS client library and message packages: only cvmpc_ros/nodes/ may import them
ROS = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "std_srvs", "geometry_msgs", "sensor_msgs",
       "trajectory_msgs", "diagnostic_msgs", "visualization_msgs", "rosgraph_msgs", "launch", "launch_ros"}
#: the simulator side: only the packages that run simulations (evaluation, demos, cli) may import it
SIM = {"mujoco", "sim_bridge"}
SIM_USERS = {"evaluation", "demos", "cli"}


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "nodes" not in p.relative_to(PKG).parts)


def _controller_side(p: Path) -> bool:
    parts = p.relative_to(PKG).parts
    return len(parts) == 1 or parts[0] not in SIM_USERS


def _imports(p: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(p.read_text(), str(p))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_every_module_is_walked() -> None:
    mods = _modules()
    assert len(mods) > 40 and any(_controller_side(p) for p in mods) and not all(_controller_side(p) for p in mods)
    # the walk sees lazy imports: this file's own function-level imports are found
    assert "subprocess" in _imports(Path(__file__))


def test_no_ros_outside_nodes_and_no_simulator_on_the_controller_side() -> None:
    bad = []
    for p in _modules():
        for m in _imports(p):
            top = m.split(".")[0]
            node_module = m.startswith("cvmpc_ros.nodes.") and m != "cvmpc_ros.nodes.processes"
            if top in ROS or (node_module and p.relative_to(PKG).parts[0] != "cli"):
                bad.append(f"{p.relative_to(PKG.parent)} imports {m}")
            if _controller_side(p) and top in SIM:
                bad.append(f"{p.relative_to(PKG.parent)} imports {m} (controller side)")
    assert not bad, "\n".join(bad)


def test_importing_the_controller_side_loads_neither_rclpy_nor_mujoco() -> None:
    names = [".".join(("cvmpc_ros", *p.relative_to(PKG).with_suffix("").parts)).removesuffix(".__init__")
             for p in _modules() if _controller_side(p)]
    code = (
        "import sys, importlib\n"
        f"for m in {names!r}:\n"
        "    importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'mujoco', 'sim_bridge'))\n"
        "print(','.join(bad))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"core imported: {r.stdout.strip()}"
