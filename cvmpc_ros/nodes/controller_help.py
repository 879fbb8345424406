"""The ``controller`` node's ``--help``: its topics, service, parameters and statuses (text, no ROS).

:data:`HELP` lists the interfaces :mod:`cvmpc_ros.nodes.controller_node` wires; the parameter
lines come from the node's parameter table (:func:`cvmpc_ros.control.assembly.parameters_help`).
"""

from __future__ import annotations

from cvmpc_ros.control.assembly import parameters_help

HELP = """\
A named waiter controller as a ROS 2 node (node name 'controller').

Subscribes:
  /joint_states      sensor_msgs/JointState     measured q, dq of the profile's 7 joints (best effort, depth 1;
                                                sync mode: RELIABLE, every state). Its stamps are the
                                                robot's clock, which times everything this node does
  /goal_pose         geometry_msgs/PoseStamped  tray goal position, frame 'world' (world_frame);
                                                the orientation is not used (the tray is kept level)
Publishes:
  joint_command      trajectory_msgs/JointTrajectory  every period: a rolling trajectory for all 7
                                                joints (points on the 20 ms grid with positions,
                                                velocities, accelerations, the last at rest), as a
                                                stock joint_trajectory_controller takes it; remap to
                                                the arm controller's topic on hardware
  /tray/pose         geometry_msgs/PoseStamped   commanded tray pose (newest knot), frame 'world'
  /tray/twist        geometry_msgs/TwistStamped  commanded tray velocity [v; w], frame 'world'
  /tray/accel        geometry_msgs/AccelStamped  commanded tray acceleration [a; alpha], frame 'world'
  /diagnostics       diagnostic_msgs/DiagnosticArray  ~1 Hz and on change: status (idle | moving |
                                                reached | halted-stale-state | halted-limit |
                                                rejected-goal), reason, last_rejection, loop rate,
                                                step time median / p95 [ms], tracking error
Services:
  ~/enable           std_srvs/SetBool   false: brake to rest and stay idle; true: wait for a goal
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/controller.yaml; the real arm's
hardware-safe values in config/controller_real.yaml):
{parameters}
Statuses: halted-stale-state (stale or invalid joint states) and halted-limit (a joint position
limit, the motion bounds, or no usable MPC step) brake after the committed knots and wait for a
new goal (with halt_disables, for ~/enable true first).
"""


def help_text() -> str:
    """The whole ``--help`` description: :data:`HELP` with the parameter lines filled in."""
    return HELP.replace("{parameters}", parameters_help())
