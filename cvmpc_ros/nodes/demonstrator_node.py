"""``demonstrator``: collects demonstration episodes through the ROS graph.

The demonstrator of the paper is the friction-constrained MPC; on the graph it is a
``controller`` node with ``controller:=mpc-friction`` (driving the robot to ``/goal_pose``) plus
this node, which only *sequences* episodes and never runs the MPC itself.

``source:=sim`` (default) resets the simulator per episode and judges the outcome from its ground
truth (``/sim/*``); ``source:=operator`` (the real robot) homes the arm through the controller,
waits for the operator's ``~/object_placed``, judges reaching by forward kinematics of
``/joint_states`` and takes a slip only from the operator's ``~/mark_slip`` (``cvmpc mark-slip``).
The steps are :class:`cvmpc_ros.demos.sequencer.Sequencer`'s (ROS-free); this module declares the
parameters, wires topics and services and converts messages. A graph (``--help``: the interfaces)::

    sim_bridge   --ros-args -p object:=cube -p sync:=true
    controller   --ros-args -p controller:=mpc-friction -p object:=cube -p sync:=true
    recorder     --ros-args -p output_dir:=bags
    demonstrator --ros-args -p episodes:=10 -p seed:=0 -p object:=cube
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from cvmpc_ros.demos.monitor import EpisodeMonitor, tray_speed  # noqa: F401 - re-exported (lived here)
from cvmpc_ros.demos.sequencer import DemonstratorConfig, Sequencer

_D = DemonstratorConfig()  # the judge's thresholds are the defaults (cvmpc_ros.evaluation.metrics)
HELP = f"""\
Collects demonstrations through the ROS graph (node name 'demonstrator'): the demonstrator is
a 'controller' node running controller:=mpc-friction plus this sequencing node, which per episode
resets the simulator (source sim) or homes the arm and waits for the operator (source operator),
starts a recorder episode, publishes a random goal and waits for the outcome (reached at rest,
slip, time_limit, or the controller halted), then stops the episode.

Calls (std_srvs/Trigger unless noted):
  /sim_bridge/reset                         reset robot and object (source sim only)
  /recorder/start_episode, /recorder/stop_episode, /recorder/mark_slip
  /recorder/set_parameters                  rcl_interfaces/SetParameters: the bag's metadata.*
  /controller/enable                        std_srvs/SetBool, if present: off across the reset
Serves (source operator; 'cvmpc mark-slip' calls them):
  ~/object_placed    std_srvs/Trigger  the operator has put the object on the tray: start the episode
  ~/mark_slip        std_srvs/Trigger  the operator saw the object slip: end the episode as slip
Publishes:
  /goal_pose         geometry_msgs/PoseStamped  frame 'world', reliable + transient local
Subscribes:
  /sim/tray_pose     geometry_msgs/PoseStamped  source sim: ground-truth tray pose (at goal, at rest)
  /sim/slip          std_msgs/Float64           source sim: ground-truth object displacement [m]
  /joint_states      sensor_msgs/JointState     source operator: tray by forward kinematics
  /diagnostics       diagnostic_msgs/DiagnosticArray  the controller's status (halted, rejected)
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/demonstrator.yaml):
  source             'sim' (default) or 'operator' (the real robot: no simulator, no /sim/*)
  episodes           number of episodes (default 1)
  seed               goal seed: the goals of 'cvmpc eval --seed' (default 0)
  start              start configuration 'center' or 'left' (default 'center'; as the bridge's)
  object             object name, for the bag metadata (default 'cube'; as the bridge's)
  controller         the controller node's controller, for the metadata (default 'mpc-friction')
  robot              robot profile 'panda' | 'fr3' | a YAML path (default 'panda'; operator: FK, home)
  time_limit         [s] robot time per episode (default 8.0)
  goal_tolerance     [m] tray-goal distance that counts as reached (default {_D.goal_tolerance:g})
  rest_tolerance     [-] ||[v; w]|| (m/s, rad/s) that counts as at rest (default {_D.rest_tolerance:g})
  settle_steps       consecutive states at the goal and at rest (default 5)
  slip_limit         [m] sim: object displacement that ends an episode (default {_D.slip_limit:g})
  mark_slip          sim: call /recorder/mark_slip when the slip limit is crossed (default true)
  wall_time_limit    [s] wall time per episode before giving up; <= 0: 10 x time_limit + 30
  service_timeout    [s] wait for the services at startup (default 30)
  home_position      [m] operator: home tray position x, y, z (default []: the start configuration's)
  home_time_limit    [s] operator: robot time to reach home (default 20)
  place_timeout      [s] operator: wait for ~/object_placed; <= 0: for ever (default 0)
  slip_grace         [s] operator: a mark still counts this long after reached / timeout (default 1.0)
  judge_period       [s] operator: stamp time between judged joint states (default 0.02)
  reset_service, recorder, controller_enable   service names / recorder node name
"""


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="demonstrator", description=HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(remove_ros_args(["demonstrator", *argv])[1:])


def _run_node(ros_argv: list[str]) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool, Trigger

    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes.conversions import joint_state_to_arrays, pose_stamped_to_arrays, to_pose_stamped
    from cvmpc_ros.nodes.service_calls import RecorderClient, ServiceCaller

    class Demonstrator(Node):
        def __init__(self) -> None:
            super().__init__("demonstrator")
            self.monotonic, self.info, self.warning = time.monotonic, self.get_logger().info, self.get_logger().warning

            def p(name: str, default: Any) -> Any:
                desc = ParameterDescriptor(description=f"see demonstrator --help ({name})")
                if default is None:  # no default: a double array, unset unless given
                    return self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, desc).value
                return self.declare_parameter(name, default, desc).value

            self.cfg = cfg = DemonstratorConfig.from_parameters(p)
            reset = str(p("reset_service", "/sim_bridge/reset"))
            rec = str(p("recorder", "/recorder"))
            enable = str(p("controller_enable", "/controller/enable"))
            self.ex = SingleThreadedExecutor(context=self.context)
            self.ex.add_node(self)
            self.calls = ServiceCaller(self.ex, self.warning)
            self.cli_reset = self.create_client(Trigger, reset)
            self.rec = RecorderClient(self, self.calls, rec)
            self.start_episode, self.stop_episode = self.rec.start_episode, self.rec.stop_episode
            self.mark_slip, self.set_metadata = self.rec.mark_slip, self.rec.set_metadata
            self.cli_enable = self.create_client(SetBool, enable) if enable else None
            goal_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.pub_goal = self.create_publisher(PoseStamped, "/goal_pose", goal_qos)
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
            judge = home = None
            if cfg.source == "sim":
                self.create_subscription(PoseStamped, "/sim/tray_pose", self.on_tray, qos)
                self.create_subscription(Float64, "/sim/slip", self.on_slip, qos)
            else:
                from cvmpc_ros.demos.operator import TrayJudge, home_position
                from cvmpc_ros.robot.model import build_robot_model

                model = build_robot_model(cfg.robot)
                self.names = list(model.config.joint_names)
                judge, home = TrayJudge(model, cfg.judge_period), home_position(model, cfg.start, cfg.home_position)
                self.create_subscription(JointState, "/joint_states", self.on_joint_state, qos)
                self.create_service(Trigger, "~/object_placed", self.on_object_placed)
                self.create_service(Trigger, "~/mark_slip", self.on_mark_slip)
            self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 10)
            self.seq = Sequencer(cfg, self, judge, home)

        # ------------------------------------------------------------ callbacks -> the sequencer
        def on_tray(self, msg: PoseStamped) -> None:
            try:
                pos, quat, _, t = pose_stamped_to_arrays(msg)
            except CvmpcError:
                return
            self.seq.on_tray(t, pos, quat)

        def on_slip(self, msg: Float64) -> None:
            self.seq.on_slip(msg.data)

        def on_joint_state(self, msg: JointState) -> None:
            try:
                q, dq, t = joint_state_to_arrays(msg, self.names)
            except CvmpcError as exc:
                self.get_logger().warning(f"joint state ignored: {exc}", throttle_duration_sec=2.0)
                return
            self.seq.on_joint_state(t, q, dq)

        def on_diagnostics(self, msg: DiagnosticArray) -> None:
            for st in msg.status:
                self.seq.on_diagnostics(str(st.name), {kv.key: kv.value for kv in st.values})

        def _answer(self, result: tuple[bool, str], response: Trigger.Response) -> Trigger.Response:
            response.success, response.message = result
            if result[0]:  # rclpy: one severity per call site
                self.get_logger().info(response.message)
            else:
                self.get_logger().warning(response.message)
            return response

        def on_object_placed(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            return self._answer(self.seq.on_object_placed(), response)

        def on_mark_slip(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            return self._answer(self.seq.on_mark_slip(), response)

        # ------------------------------------------------------------ the port (DemoPort)
        def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
            return self.calls.spin_until(cond, timeout)

        def reset_sim(self) -> str:
            return self.calls.trigger(self.cli_reset, "simulator reset")

        def publish_goal(self, goal: np.ndarray) -> None:
            self.pub_goal.publish(to_pose_stamped(goal, [1.0, 0.0, 0.0, 0.0], "world", self.get_clock().now().to_msg()))

        def enable_controller(self, on: bool) -> None:
            if self.cli_enable is None:
                return
            res = self.calls.call(self.cli_enable, SetBool.Request(data=on), "controller enable")
            if not res.success:
                self.warning(f"{self.cli_enable.srv_name}({on}): {res.message}")

        def wait_for_services(self) -> None:
            sim = self.cfg.source == "sim"
            self.calls.wait_ready([*self.rec.required, *([self.cli_reset] if sim else [])],
                                  self.cfg.service_timeout, f"start {'sim_bridge and ' if sim else ''}recorder first")
            if not self.rec.params.service_is_ready():
                self.warning(f"{self.rec.params.srv_name} not available: bags get no metadata")
            if self.cli_enable is not None and not self.spin_until(self.cli_enable.service_is_ready, 2.0):
                self.warning(f"{self.cli_enable.srv_name} not available: is a controller node "
                             "(controller:=mpc-friction) running? Episodes will time out without one")
                self.cli_enable = None

        def run(self) -> int:
            goals = self.seq.goals()
            self.wait_for_services()
            self.seq.run(goals)
            return 0

    rclpy.init(args=ros_argv)
    node: Demonstrator | None = None
    try:
        node = Demonstrator()
        return node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        print("demonstrator: interrupted (the recorder closes the open bag)", file=sys.stderr)
        return 0  # Ctrl-C is how an operator ends a session: not a failure
    except CvmpcError as exc:  # DemoAbort included
        print(f"demonstrator: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros demonstrator``); ``argv`` without the program name."""
    argv = list(sys.argv[1:] if argv is None else argv)
    _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(["demonstrator", *argv])


if __name__ == "__main__":
    sys.exit(main())
