"""ament_python / pip build of cvmpc_ros.

``colcon build`` installs the executables into ``lib/cvmpc_ros`` (see setup.cfg), which is
where ``ros2 run cvmpc_ros <executable>`` looks; ``pip install`` puts the same entry points on
the virtual environment's PATH.
"""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "cvmpc_ros"


def _tree(src: str) -> list[tuple[str, list[str]]]:
    """All files below ``src`` as data_files entries under share/<package>/<src>."""
    entries = []
    for root, _dirs, files in os.walk(src):
        paths = [os.path.join(root, f) for f in files if not f.endswith(".pyc")]
        if paths:
            entries.append((os.path.join("share", PACKAGE, root), paths))
    return entries


# Executables: ``ros2 run cvmpc_ros NAME``. Later issues add the remaining nodes.
CONSOLE_SCRIPTS = [
    "cvmpc = cvmpc_ros.cli.main:main",
    "sim_bridge = sim_bridge.node:main",
    "controller = cvmpc_ros.nodes.controller_node:main",
    "recorder = cvmpc_ros.nodes.recorder_node:main",
    "replay = cvmpc_ros.nodes.replay_node:main",
    "demonstrator = cvmpc_ros.nodes.demonstrator_node:main",
    "command_relay = cvmpc_ros.nodes.relay_node:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        *_tree("config"),
        ("share/" + PACKAGE + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="cvmpc_ros developers",
    maintainer_email="cvmpc@example.com",
    description="Conservative Value MPC for the robot-waiter task on a Franka arm (Panda or FR3).",
    license="BSD-3-Clause",
    python_requires=">=3.10",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
