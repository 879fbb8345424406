"""``sim_bridge``: the ROS 2 node that owns the MuJoCo simulator of the waiter scene, playing the
robot and its Jazzy ``joint_trajectory_controller`` (:class:`sim_bridge.jtc.TrajectoryExecutor`).

The logic (the robot clock and ``~/reset``'s clock grid, real-time and lockstep stepping, what is
published when) is :mod:`sim_bridge.bridge`'s, the parameter table and what it builds
:mod:`sim_bridge.assembly`'s; this file declares the parameters, wires the topics (all reliable,
keep-last depth 10), the real-time thread and the service, converts messages and logs JTC's
rejections (a new kind always, repeats throttled). Interfaces: :data:`HELP` (``--help``).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
from collections.abc import Callable, Sequence

from cvmpc_ros.nodes.runtime import spin_node

HELP = """\
The MuJoCo simulation of the robot waiter (a Franka Panda or FR3) as a ROS 2 node (node name
'sim_bridge'), with the robot's joint_trajectory_controller (ROS 2 Jazzy JTC) emulated.

Publishes (robot-clock stamps from 1.0 s, reliable QoS depth 10):
  /joint_states      sensor_msgs/JointState     measured q, dq, tau of the 7 arm joints
                     (panda_joint1..7; fr3_joint1..7 with robot:=fr3)
  /clock             rosgraph_msgs/Clock        simulation time (use_sim_time for other nodes)
  /sim/tray_pose     geometry_msgs/PoseStamped  tray pose, frame 'world' (robot base)
  /sim/object_pose   geometry_msgs/PoseStamped  object pose, frame 'tray'
  /sim/slip          std_msgs/Float64           object displacement on the tray since reset [m]
  /sim/markers       visualization_msgs/MarkerArray  tray, object and goal for RViz, frame 'world'
  /diagnostics       diagnostic_msgs/DiagnosticArray  trajectories received, rejected (and the
                     last reason), replaced, command timeouts, the least time a stamped
                     trajectory had left at its receipt (min_time_left_ms); 1 Hz
Subscribes:
  joint_command      trajectory_msgs/JointTrajectory, executed as a JTC does: all 7 joints,
                     strictly increasing time_from_start, last point at rest, no effort; stamp
                     zero = start on arrival, a trajectory wholly in the past is rejected; a new
                     message replaces the running one; the last point is held
  /goal_pose         geometry_msgs/PoseStamped  only shown as a marker
Services:
  ~/reset            std_srvs/Trigger           put robot and object back to the start; if the
                     simulation ran, the clock jumps to the next multiple of 100 s at least 0.1 s
                     ahead (each episode then starts at a round clock value, so a lockstep run
                     repeats bit for bit) and a stamped trajectory whose first point lies more
                     than 0.05 s before that is ignored (the robot was moved under it)
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/sim_bridge.yaml):
  robot              robot profile: a name of config/robots/ ('panda', 'fr3') or a YAML path
                     (default 'panda'); joint names, limits, starts and the model come from it
  arm_prefix         prefix of the joint names (default '': the profile's, panda_ / fr3_; e.g.
                     left_fr3_ for an arm whose franka_ros2 arm_id is left_fr3)
  object             object name or YAML path (default 'cube')
  start              start configuration 'center' or 'left' (default 'center')
  sync               lockstep: each valid joint_command advances one control period (default false)
  tracking           the simulated robot's joint controller: 'computed_torque' (default) or
                     'franka_pid' (franka_ros2's effort PID with gravity compensation)
  interpolate_from_desired_state  JTC: splice a new trajectory onto the desired state (default
                     true, as franka_ros2) instead of the measured one
  allow_nonzero_velocity_at_trajectory_end  JTC: accept a last point that moves (default false)
  cmd_timeout        [s] JTC: hold the measured position this long after the last point
                     (default 0.0 = off, JTC's default)
  joint_state_rate   [Hz] real time: /joint_states rate, 1..1000 (default 500);
                     sync: one state per command
  clock_rate         [Hz] real time: /clock rate, at most joint_state_rate (default 100; every
                     subscriber with use_sim_time handles each /clock message)
  marker_rate        [Hz] /sim/markers rate (default 10)
"""

def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="sim_bridge", description=HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(remove_ros_args(["sim_bridge", *argv])[1:])


def _run_node(args: argparse.Namespace, ros_argv: list[str]) -> int:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock as ClockMsg
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory
    from visualization_msgs.msg import MarkerArray

    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes import conversions as cv
    from cvmpc_ros.nodes.parameters import declare_parameters
    from sim_bridge.assembly import PARAMS, build_core
    from sim_bridge.bridge import Pacer, Publication, RejectionLog, run_paced
    from sim_bridge.jtc import TrajectoryRejected
    from sim_bridge.markers import GOAL_ID

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class SimBridge(Node):
        def __init__(self) -> None:
            super().__init__("sim_bridge")

            v = declare_parameters(self, PARAMS)  # typed by their defaults (rclpy checks)
            self.core = build_core(v, wall=time.monotonic())
            self.rejections = RejectionLog()

            self.pub = {topic: self.create_publisher(kind, topic, qos) for kind, topic in (
                (JointState, "/joint_states"), (ClockMsg, "/clock"), (PoseStamped, "/sim/tray_pose"),
                (PoseStamped, "/sim/object_pose"), (Float64, "/sim/slip"), (MarkerArray, "/sim/markers"),
                (DiagnosticArray, "/diagnostics"))}
            self.create_subscription(JointTrajectory, "joint_command", self.on_command, qos)
            self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, qos)
            self.create_service(Trigger, "~/reset", self.on_reset)

            self.steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.lock = threading.Lock()  #: the core: real-time thread vs callbacks
            self.running = True
            self.publish(self.core.current())
            if self.core.cfg.sync:
                self.create_timer(0.5, self.on_idle, clock=self.steady)
            else:
                # The 500 Hz loop runs in its own thread, paced by the monotonic clock: a 2 ms rclpy
                # timer costs about a third of a core in executor overhead alone on this machine.
                # The executor thread keeps the commands, goals and services.
                self.rt_thread = threading.Thread(target=self.run_real_time, name="sim_bridge_rt", daemon=True)
                self.rt_thread.start()
            self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
            self.get_logger().info(f"sim_bridge: {self.core.describe()}")

        def publish(self, pub: Publication) -> None:
            t = cv.sec_to_time(pub.stamp)
            res = pub.res
            if pub.clock:
                self.pub["/clock"].publish(ClockMsg(clock=t))
            self.pub["/joint_states"].publish(cv.to_joint_state(res.q, res.dq, t, self.core.names, effort=res.tau))
            if pub.truth:
                self.pub["/sim/tray_pose"].publish(cv.to_pose_stamped(res.tray_pos, res.tray_quat, "world", t))
                self.pub["/sim/object_pose"].publish(cv.to_pose_stamped(res.object_pos, res.object_quat, "tray", t))
                self.pub["/sim/slip"].publish(Float64(data=float(res.slip)))
            if pub.markers:
                specs = [cv.MarkerSpec(*m) for m in self.core.markers()]
                self.pub["/sim/markers"].publish(cv.to_marker_array(
                    specs, "world", t, "sim_bridge", delete_ids=() if self.core.goal is not None else (GOAL_ID,)))

        def step(self, step: Callable[[], Publication | None]) -> None:
            """One step of the core, then its state (caller holds the lock); a failed step is logged."""
            try:
                pub = step()
            except CvmpcError as exc:  # validated already; keep running whatever happens
                self.get_logger().warning(f"step failed: {exc}", throttle_duration_sec=1.0)
                return
            if pub is not None:
                self.publish(pub)

        def publish_diagnostics(self) -> None:
            with self.lock:
                values, stamp = self.core.diagnostic_values(), cv.sec_to_time(self.core.now())
            self.pub["/diagnostics"].publish(cv.to_diagnostic_array(
                f"{self.get_name()}: simulated robot", "ok", "running", values,
                stamp=stamp, hardware_id=f"{self.core.sim.panda_cfg.name}-sim"))

        def on_command(self, msg: JointTrajectory) -> None:
            raw = cv.joint_trajectory_msg_to_raw(msg)
            with self.lock:
                try:  # taken at the next update (JTC)
                    taken = self.core.receive(raw)
                except TrajectoryRejected as exc:
                    text = f"joint_command rejected ({self.core.jtc.stats.rejected} so far): {exc.reason}"
                    # a new kind of rejection: always in the log (rclpy: one call site per throttle setting)
                    if self.rejections.is_new_kind(exc.reason):
                        self.get_logger().warning(text)
                    else:
                        self.get_logger().warning(text, throttle_duration_sec=2.0)
                    return
                if not taken:
                    self.get_logger().info("joint_command computed before the last ~/reset: ignored",
                                           throttle_duration_sec=1.0)
                    return
                if self.core.cfg.sync:
                    self.step(self.core.step_sync)

        def shutting_down(self) -> bool:
            return not self.running or not self.context.ok()

        def run_real_time(self) -> None:
            """The real-time thread: every tick, advance the physics to the wall clock and publish."""
            run_paced(Pacer(1.0 / self.core.cfg.joint_state_rate), self.on_tick, self.shutting_down,
                      lambda exc: self.get_logger().error(f"real-time tick failed: {exc!r}", throttle_duration_sec=1.0))

        def on_tick(self) -> None:
            with self.lock:
                if not self.shutting_down():
                    self.step(lambda: self.core.tick(time.monotonic()))

        def on_goal(self, msg: PoseStamped) -> None:
            with contextlib.suppress(CvmpcError):  # the controller reports bad goals; nothing to show
                self.core.goal = cv.pose_stamped_to_arrays(msg)[0]

        def on_idle(self) -> None:
            with self.lock:
                pub = self.core.idle_publication()
                if pub is not None:
                    self.publish(pub)

        def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                with self.lock:
                    self.publish(self.core.reset(time.monotonic()))
            except CvmpcError as exc:
                response.success, response.message = False, str(exc)
                return response
            response.success = True
            response.message = f"reset to '{self.core.cfg.start}' at t = {self.core.now():.3f} s"
            self.get_logger().info(response.message)
            return response

        def stop(self) -> None:
            self.running = False
            if hasattr(self, "rt_thread"):
                self.rt_thread.join(timeout=1.0)

    return spin_node("sim_bridge", SimBridge, ros_argv, on_exit=SimBridge.stop)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros sim_bridge`` / ``python -m sim_bridge.node``): ``argv`` without the
    program name (default ``sys.argv[1:]``), ROS arguments included; returns 0, or 2 for a bad parameter
    (one line on stderr)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(args, ["sim_bridge", *argv])


if __name__ == "__main__":
    sys.exit(main())
