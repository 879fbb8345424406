"""Launch the simulated waiter: ``sim_bridge`` and ``controller`` with the package's parameter files.

    ros2 launch cvmpc_ros sim.launch.py                                  # real time, mpc-friction, cube
    ros2 launch cvmpc_ros sim.launch.py controller:=mpc-orientation object:=glass sync:=true
    ros2 launch cvmpc_ros sim.launch.py robot:=fr3                       # the FR3 profile

A thin declaration for ROS 2 installs (``launch`` / ``launch_ros`` are not installable in the
development venv): both nodes read ``config/sim_bridge.yaml`` and ``config/controller.yaml`` from
the package share directory, exactly the files the tests use, and the launch arguments override
the controller name, the robot profile and the object (of both: the simulated one and the one the
controller believes) and the lockstep mode of both. The simulation's hardware-safety values are
those of config/controller.yaml (enabled from the start; the real arm's are in
config/controller_real.yaml, see real.launch.py); test/test_launch_files.py checks the declared
nodes, parameters and remaps against the executables. The controller times everything by the
joint states' stamps (the bridge's simulation clock); ``use_sim_time`` only puts its log times on
that clock too.
Then publish a goal, e.g. ``ros2 topic pub --once /goal_pose geometry_msgs/PoseStamped
"{header: {frame_id: world}, pose: {position: {x: 0.45, y: 0.25, z: 0.5}}}"``.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory  # type: ignore[import-not-found]
from launch.actions import DeclareLaunchArgument  # type: ignore[import-not-found]
from launch.substitutions import LaunchConfiguration  # type: ignore[import-not-found]
from launch_ros.actions import Node  # type: ignore[import-not-found]
from launch_ros.parameter_descriptions import ParameterValue  # type: ignore[import-not-found]

# (ruff and mypy take "launch" for the repo's launch/ folder: hence its own block and attr-defined)
from launch import LaunchDescription  # type: ignore[import-not-found,attr-defined]

PACKAGE = "cvmpc_ros"


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    controller = LaunchConfiguration("controller")
    obj = LaunchConfiguration("object")
    robot = LaunchConfiguration("robot")
    sync = ParameterValue(LaunchConfiguration("sync"), value_type=bool)
    return LaunchDescription([
        DeclareLaunchArgument("controller", default_value="mpc-friction",
                              description="controller name of config/controllers/ (or a YAML path)"),
        DeclareLaunchArgument("robot", default_value="panda",
                              description="robot profile of config/robots/ (panda | fr3) or a YAML path"),
        DeclareLaunchArgument("object", default_value="cube",
                              description="object on the simulated tray, and the one the controller believes"),
        DeclareLaunchArgument("sync", default_value="false",
                              description="lockstep: the bridge advances one period per command, "
                                          "the controller steps once per joint state"),
        Node(
            package=PACKAGE, executable="sim_bridge", name="sim_bridge", output="screen",
            parameters=[os.path.join(config, "sim_bridge.yaml"), {"robot": robot, "object": obj, "sync": sync}],
        ),
        Node(
            package=PACKAGE, executable="controller", name="controller", output="screen",
            parameters=[os.path.join(config, "controller.yaml"),
                        {"controller": controller, "robot": robot, "object": obj, "sync": sync,
                         "use_sim_time": True}],
        ),
    ])
