"""The package builds with colcon into an ament install tree that `ros2 run` would use."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: What ``ros2 run cvmpc_ros <executable>`` can launch (later issues extend this list).
EXECUTABLES = ["cvmpc", "sim_bridge", "controller", "demonstrator", "recorder", "replay", "command_relay"]


def _copy_source(dst: Path) -> None:
    ignore = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "__pycache__", "*.egg-info",
                                    ".mypy_cache", ".ruff_cache", ".pytest_cache", "out")
    shutil.copytree(ROOT, dst, ignore=ignore)


@pytest.fixture(scope="module")
def install_tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ws = tmp_path_factory.mktemp("colcon_ws")
    _copy_source(ws / "src" / "cvmpc_ros")
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    colcon = shutil.which("colcon", path=env["PATH"])
    assert colcon is not None, "colcon is not installed (requirements-dev.txt)"
    r = subprocess.run([colcon, "build"], cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"colcon build failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return ws / "install"


def test_package_xml_is_valid_format3() -> None:
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(ROOT / "package.xml"))
    pkg.validate()
    assert pkg.package_format == 3 and pkg.name == "cvmpc_ros"
    deps = {d.name for d in pkg.exec_depends}
    for needed in ("rclpy", "sensor_msgs", "trajectory_msgs", "geometry_msgs", "std_srvs", "ament_index_python"):
        assert needed in deps, f"package.xml lacks <exec_depend>{needed}</exec_depend>"
    assert pkg.get_build_type() == "ament_python"


def test_executables_installed(install_tree: Path) -> None:
    libdir = install_tree / "cvmpc_ros" / "lib" / "cvmpc_ros"
    present = sorted(p.name for p in libdir.iterdir()) if libdir.is_dir() else []
    missing = [e for e in EXECUTABLES if e not in present]
    assert not missing, f"missing in {libdir}: {missing} (present: {present})"
    for e in EXECUTABLES:
        assert os.access(libdir / e, os.X_OK), f"{libdir / e} is not executable"


def test_executables_answer_help(install_tree: Path) -> None:
    prefix = install_tree / "cvmpc_ros"
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site))
    for e in EXECUTABLES:
        r = subprocess.run([sys.executable, str(prefix / "lib" / "cvmpc_ros" / e), "--help"], env=env,
                           capture_output=True, text=True, timeout=120, cwd=install_tree)
        assert r.returncode == 0 and "usage" in r.stdout.lower(), f"{e} --help: rc {r.returncode}\n{r.stderr[-2000:]}"


def test_share_directory_found_by_ament_index(install_tree: Path) -> None:
    prefix = install_tree / "cvmpc_ros"
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site))
    code = (
        "from ament_index_python.packages import get_package_share_directory as g\n"
        "import pathlib, cvmpc_ros, cvmpc_ros.paths as p\n"
        "s = pathlib.Path(g('cvmpc_ros'))\n"
        "print(s)\nprint(p.config_dir())\nprint(cvmpc_ros.__file__)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                       cwd=install_tree)
    assert r.returncode == 0, r.stderr
    share, cfg, mod = r.stdout.split()
    assert Path(share) == prefix / "share" / "cvmpc_ros"
    assert Path(cfg) == Path(share) / "config", f"config resolved to {cfg}, not the share dir {share}"
    assert (Path(cfg) / "robots" / "panda.yaml").is_file() and any((Path(cfg) / "objects").glob("*.yaml"))
    assert Path(mod).is_relative_to(prefix), f"imported the source tree's package, not the install: {mod}"
