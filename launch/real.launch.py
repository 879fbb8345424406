"""Launch the waiter on the real arm (franka_ros2): ``controller`` and ``recorder``, + ``demonstrator``.

    ros2 launch franka_bringup franka.launch.py robot_type:=fr3 robot_ip:=<ip>   # the arm first, with
        # config/franka_jtc.yaml loaded after franka_ros2's controllers file (fr3_arm_controller)
    ros2 launch cvmpc_ros real.launch.py                                  # FR3, mpc-friction, cube
    ros2 launch cvmpc_ros real.launch.py namespace:=NS1 demonstrator:=true episodes:=20

A thin declaration for ROS 2 installs (``launch`` / ``launch_ros`` are not installable in the
development venv; test/test_launch_files.py checks every node, parameter and remap declared here
against the executables). The controller reads ``config/controller_real.yaml``, the hardware-safe
values: it starts disabled (``ros2 service call /controller/enable std_srvs/srv/SetBool "{data:
true}"`` once the arm, the tray and the object are ready), every halt disables it again, it uses half
the acceleration and jerk limits, and every sent knot stays in the workspace box and above the table
plane (measure ``table_height`` for your set-up first). ``use_sim_time`` is false: the controller
times everything by the joint states' stamps (the robot's clock). Remaps: the controller's
``joint_command`` goes to the arm's joint_trajectory_controller topic and ``/joint_states`` is read
from franka_ros2's 1 kHz ``franka/joint_states`` (joint_state_broadcaster; the merged
``joint_states`` of joint_state_publisher comes at only 30 Hz). Both are relative: inside
``namespace`` they resolve to ``/<namespace>/...``, as franka_ros2's own topics do. The recorder
records with ``source: operator`` (no /sim/* topics) and the same remaps; the demonstrator
(``demonstrator:=true``) sequences operator episodes (home, wait for ``~/object_placed``, a goal, the
outcome) and enables the controller for each of them.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory  # type: ignore[import-not-found]
from launch.actions import DeclareLaunchArgument  # type: ignore[import-not-found]
from launch.conditions import IfCondition  # type: ignore[import-not-found]
from launch.substitutions import LaunchConfiguration  # type: ignore[import-not-found]
from launch_ros.actions import Node  # type: ignore[import-not-found]
from launch_ros.parameter_descriptions import ParameterValue  # type: ignore[import-not-found]

# (ruff and mypy take "launch" for the repo's launch/ folder: hence its own block and attr-defined)
from launch import LaunchDescription  # type: ignore[import-not-found,attr-defined]

PACKAGE = "cvmpc_ros"


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    ns = LaunchConfiguration("namespace")
    robot = LaunchConfiguration("robot")
    controller = LaunchConfiguration("controller")
    obj = LaunchConfiguration("object")
    # relative targets: resolved in the namespace, like franka_ros2's topics
    command = [("joint_command", LaunchConfiguration("command_topic")),
               ("/joint_states", LaunchConfiguration("joint_states_topic"))]
    recorded = [("/joint_command", LaunchConfiguration("command_topic")),
                ("/joint_states", LaunchConfiguration("joint_states_topic"))]
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the arm (franka_ros2's 'namespace'); '' = none"),
        DeclareLaunchArgument("robot", default_value="fr3",
                              description="robot profile of config/robots/ (fr3 | panda) or a YAML path"),
        DeclareLaunchArgument("controller", default_value="mpc-friction",
                              description="controller name of config/controllers/ (or a YAML path)"),
        DeclareLaunchArgument("object", default_value="cube",
                              description="the object on the tray (the one the controller believes)"),
        DeclareLaunchArgument("command_topic", default_value="fr3_arm_controller/joint_trajectory",
                              description="the arm's joint_trajectory_controller topic (relative: in the namespace)"),
        DeclareLaunchArgument("joint_states_topic", default_value="franka/joint_states",
                              description="the arm's joint states (franka_ros2: joint_state_broadcaster, 1 kHz)"),
        DeclareLaunchArgument("output_dir", default_value="bags", description="the recorder's bag directory"),
        DeclareLaunchArgument("demonstrator", default_value="false",
                              description="also run the demonstrator (operator episodes, source: operator)"),
        DeclareLaunchArgument("episodes", default_value="10", description="the demonstrator's episodes"),
        Node(
            package=PACKAGE, executable="controller", name="controller", namespace=ns, output="screen",
            parameters=[os.path.join(config, "controller_real.yaml"),
                        {"robot": robot, "controller": controller, "object": obj, "use_sim_time": False}],
            remappings=command,
        ),
        Node(
            package=PACKAGE, executable="recorder", name="recorder", namespace=ns, output="screen",
            parameters=[os.path.join(config, "recorder.yaml"),
                        {"source": "operator", "output_dir": LaunchConfiguration("output_dir"),
                         "metadata.controller": controller, "metadata.object": obj, "use_sim_time": False}],
            remappings=recorded,
        ),
        Node(
            package=PACKAGE, executable="demonstrator", name="demonstrator", namespace=ns, output="screen",
            condition=IfCondition(LaunchConfiguration("demonstrator")),
            parameters=[os.path.join(config, "demonstrator.yaml"),
                        {"source": "operator", "robot": robot, "controller": controller, "object": obj,
                         "episodes": ParameterValue(LaunchConfiguration("episodes"), value_type=int),
                         # relative: the recorder and controller of this namespace
                         "recorder": "recorder", "controller_enable": "controller/enable",
                         "use_sim_time": False}],
            remappings=[("/joint_states", LaunchConfiguration("joint_states_topic"))],
        ),
    ])
