"""``controller``: the ROS 2 node that runs a named waiter controller (MPC or CV-MPC).

It reads ``/joint_states`` and ``/goal_pose`` and publishes, once per control period, a rolling
``trajectory_msgs/JointTrajectory`` on ``joint_command`` that a stock joint_trajectory_controller
accepts: the knots already sent for the next periods, the MPC's new knot and plan, and a braking
tail ending at rest (:mod:`cvmpc_ros.control.rolling`). Consecutive messages agree on the running
segments, so a late (up to two periods), jittered or lost message changes nothing, and silence ends
in a planned, object-safe stop. Also the commanded tray state of the newest knot (``/tray/pose``,
``/tray/twist``, ``/tray/accel``) and ``/diagnostics`` (about 1 Hz and on every status change).

Everything is timed by the robot's clock: the joint states' stamps (plus the steady time since the
newest arrived). The messages are stamped on it, so the node's own clock — ``use_sim_time`` or not
— never has to agree with the robot's. Modes (parameter ``sync``): real time, a steady-clock timer
at ``rate`` Hz; sync (lockstep with ``sim_bridge sync:=true``), one message per joint state of a new
stamp, and none while there is nothing to do (the simulation then waits).

The logic — goals, enable, staleness, halts, the messages — is the ROS-free
:class:`~cvmpc_ros.control.loop.ControlLoop`, what the parameters build and the start-up line
:mod:`cvmpc_ros.control.assembly`'s, the ``--help`` text :mod:`cvmpc_ros.nodes.controller_help`'s;
this module declares parameters, wires topics, timers and QoS, and converts messages
(:mod:`cvmpc_ros.nodes.conversions`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from trajectory_msgs.msg import JointTrajectory

from cvmpc_ros.control.assembly import ControllerNodeConfig, assemble, describe, parameter_rows
from cvmpc_ros.control.loop import Tick, clock_offset_note
from cvmpc_ros.control.rolling import start_on_arrival
from cvmpc_ros.errors import CvmpcError
from cvmpc_ros.nodes import conversions as cv
from cvmpc_ros.nodes.controller_help import help_text
from cvmpc_ros.nodes.parameters import declare_parameters
from cvmpc_ros.nodes.runtime import spin_node

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: best effort, depth 1: matches RELIABLE and best-effort drivers and keeps only the newest state
NEWEST = QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability,
                    durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog="controller", description=help_text(), formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser.parse_args(remove_ros_args(["controller", *argv])[1:])


class ControllerNode(Node):  # type: ignore[misc]
    """The controller as a node: parameters, topics, timers; the logic is :attr:`loop`."""

    def __init__(self) -> None:
        super().__init__("controller")

        cfg = ControllerNodeConfig(**declare_parameters(self, parameter_rows()))
        self.stamp_mode, self.world_frame = cfg.stamp, cfg.world_frame
        built = assemble(cfg)
        self.ctl, self.loop = built.controller, built.loop
        if built.model_ignored:
            self.get_logger().info(f"parameter model '{cfg.model}' is ignored by controller '{cfg.controller}'")
        self.names = list(self.ctl.panda.config.joint_names)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.pub_cmd = self.create_publisher(JointTrajectory, "joint_command", RELIABLE)
        self.pub_pose = self.create_publisher(PoseStamped, "/tray/pose", RELIABLE)
        self.pub_twist = self.create_publisher(TwistStamped, "/tray/twist", RELIABLE)
        self.pub_accel = self.create_publisher(AccelStamped, "/tray/accel", RELIABLE)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        sync = cfg.sync
        if sync:  # lockstep needs every state (a lost one would stall the simulation)
            self.create_subscription(JointState, "/joint_states", self.on_joint_state, RELIABLE)
            self._reader = None
        else:
            # the newest state is *taken* once per tick from a reader node no executor spins, instead
            # of waking the executor for each of a driver's 500-1000 states a second
            self._reader = rclpy.create_node(f"{self.get_name()}_state_reader", context=self.context,
                                             start_parameter_services=False, enable_rosout=False)
            self._js = self._reader.create_subscription(JointState, "/joint_states", lambda _m: None, NEWEST)
        self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, RELIABLE)
        self.create_service(SetBool, "~/enable", self.on_enable)
        self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
        if sync:
            self.create_timer(0.05, self.on_watchdog, clock=self.steady)
        else:
            self.create_timer(self.ctl.dt, self.control, clock=self.steady)
        self._last_status = ""
        self._clock_checked = False
        self._pending: Tick | None = None  #: real time: the next period's message, sent at the next tick
        self.get_logger().info(describe(cfg, built))

    def t_steady(self) -> float:
        return float(self.steady.now().nanoseconds) * 1e-9

    def take_joint_state(self) -> None:
        """Real time: hand the newest joint state (if one came since the last tick) to the loop."""
        try:
            with self._js.handle:
                got = self._js.handle.take_message(self._js.msg_type, self._js.raw)
        except Exception:  # at Ctrl-C the subscription's handle goes while a tick is in flight
            if self.context.ok():
                raise
            return
        if got is not None:
            self.on_joint_state(got[0])

    def control(self) -> None:
        """One period. Sync: the message answering the newest state, published at once. Real time: first
        the message computed at the last tick goes out — at the timer's own phase, whatever the MPC
        takes —, then the next period's message is computed (its content does not depend on when it
        is sent: it goes out during its own period, as an unpipelined one would, one tick later)."""
        ts = self.t_steady()
        if self._reader is not None:
            if self._pending is not None:
                due, self._pending = self._pending, None
                self.publish(due, ts)
            self.take_joint_state()
        try:
            tk = self.loop.tick(self.loop.tick_time(ts), ts)
            if tk is not None and self._reader is None:
                self.publish(tk, ts)
            elif tk is not None:
                self._pending = tk
        except Exception as exc:  # keep the node alive: the robot runs the last plan and its stop
            self.get_logger().error(f"control step failed, nothing published: {exc!r}",
                                    throttle_duration_sec=1.0)
        self.status_changed()

    def publish(self, tk: Tick, ts: float) -> None:
        traj = tk.trajectory
        if self.stamp_mode == "zero":
            traj = start_on_arrival(traj, self.loop.robot_time(ts))
        self.pub_cmd.publish(cv.to_joint_trajectory_msg(traj, self.names))
        stamp = cv.sec_to_time(tk.t_knot)
        wf = self.world_frame
        self.pub_pose.publish(cv.to_pose_stamped(tk.p, cv.rotation_to_quat_wxyz(tk.R), wf, stamp))
        self.pub_twist.publish(cv.to_twist_stamped(tk.v, tk.w, wf, stamp))
        self.pub_accel.publish(cv.to_accel_stamped(tk.a, tk.alpha, wf, stamp))
        self.loop.published(ts)

    def status_changed(self) -> bool:
        """Log and publish the diagnostics when the status changed; whether it did."""
        if self.loop.status == self._last_status:
            return False
        self._last_status = self.loop.status
        severity, text = self.loop.status_log()
        if severity == "warning":
            self.get_logger().warning(text)
        elif severity:  # '': a rejection, logged (throttled) where it happens
            self.get_logger().info(text)
        self.publish_diagnostics()
        return True

    def on_joint_state(self, msg: Any) -> None:
        ts = self.t_steady()
        if not any(n in self.names for n in msg.name):
            return  # not this arm's state (e.g. a gripper's)
        try:
            q, dq, stamp = cv.joint_state_to_arrays(msg, self.names)
        except CvmpcError as exc:
            self.loop.on_bad_joint_state(str(exc), ts)
            self.get_logger().warning(f"invalid joint state: {exc}", throttle_duration_sec=2.0)
            return
        new = self.loop.last_answered is None or stamp != self.loop.last_answered
        self.loop.on_joint_state(q, dq, stamp, ts)
        if not self._clock_checked:
            self._clock_checked = True
            note = clock_offset_note(stamp, float(self.get_clock().now().nanoseconds) * 1e-9)
            if note:
                self.get_logger().info(note)
        if self.loop.cfg.sync:
            if new and self.loop.active():
                self.control()  # answer each new stamp once
            else:
                self.on_watchdog()

    def on_goal(self, msg: Any) -> None:
        try:
            pos, _quat, frame, _ = cv.pose_stamped_to_arrays(msg)
        except CvmpcError as exc:
            why = f"goal dropped: {exc}"
            self.loop.reject(why)
        else:
            why = self.loop.on_goal(pos, frame)
        if why:
            self.get_logger().warning(f"goal rejected: {why}", throttle_duration_sec=1.0)
            if not self.status_changed():
                self.publish_diagnostics()  # every rejection is reported at once
            return
        self.get_logger().info(f"goal {np.round(pos, 3).tolist()} m accepted")
        if self.loop.state_waiting:
            self.control()  # answer the waiting state now (the bridge is waiting for us)

    def on_enable(self, request: Any, response: Any) -> Any:
        response.message = self.loop.set_enabled(bool(request.data))
        response.success = True
        self.get_logger().info(response.message)
        if not request.data and self.loop.state_waiting:
            self.control()
        self.status_changed()
        return response

    def on_watchdog(self) -> None:
        self.loop.check(self.t_steady())
        self.status_changed()

    def publish_diagnostics(self) -> None:
        level, message, values = self.loop.diagnostics(self.t_steady())
        values = {"controller": self.ctl.spec.name, **values}
        t = self.loop.robot_time(self.t_steady()) if self.loop.latest else 0.0
        self.pub_diag.publish(cv.to_diagnostic_array(
            f"{self.get_name()}: waiter controller", level, message, values,
            stamp=cv.sec_to_time(max(t, 0.0)), hardware_id="panda"))


def _destroy_reader(node: ControllerNode) -> None:
    if node._reader is not None:
        node._reader.destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros controller`` / ``python -m cvmpc_ros.nodes.controller_node``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    _parse_args(argv)  # --help exits here, before rclpy.init
    return spin_node("controller", ControllerNode, ["controller", *argv], on_exit=_destroy_reader)


if __name__ == "__main__":
    sys.exit(main())
