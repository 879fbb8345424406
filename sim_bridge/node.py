"""``sim_bridge``: the ROS 2 node that owns the lockstep MuJoCo simulator of the waiter scene.

It plays the role of the real Panda: it takes one-point joint commands (q, dq, ddq) on
``joint_command`` and publishes the measured joint state, the simulation clock and the ground
truth of the tray and the object. All stamps are *simulation* time (the ``/clock`` it publishes;
run other nodes with ``use_sim_time:=true``). The clock never runs backwards: ``~/reset`` restarts
the simulator but the published time keeps counting from where it was.

Modes (parameter ``sync``):

* real time (default): a steady-clock timer every control period (``config/sim.yaml``,
  0.02 s) advances the simulator by one period. A command is used once, in the first tick after
  it arrives (a newer one replaces an unused older one). In a tick without a new command the last
  target is extrapolated at constant velocity while the last command is younger than
  ``command_timeout``; once it is older (its header stamp, in simulation time, against the
  simulation clock; an unstamped command or one stamped far ahead of the simulation clock — a
  wall-clock stamp — counts from when it was received), the bridge *brakes*: the target velocity
  decays to zero along the current joint-space direction, all joints together, at
  ``brake_acceleration_scale`` times the joint acceleration limits, then holds still.
* sync (lockstep): every valid command advances exactly one control period, then the state is
  published. Until the first command (and again after a reset) the current state is republished
  at 2 Hz with an unchanged stamp so that a lockstep controller can start; a controller should
  answer each new stamp once.

Joint states: in this first version ``/joint_states`` is published once per control period
(50 Hz), or every k-th period when ``joint_state_rate`` is below that; higher rates (500 Hz)
need interpolation inside the period and are not done yet.

QoS: every topic is reliable, keep-last depth 10 (simpler than the sensor-data profile, and it
matches any subscriber).

Topics, services and parameters are listed in :data:`HELP` (``sim_bridge --help``) and in
``config/sim_bridge.yaml``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import numpy as np

from cvmpc_ros.nodes.runtime import spin_node

HELP = """\
The MuJoCo simulation of the Panda robot waiter as a ROS 2 node (node name 'sim_bridge').

Publishes (simulation time stamps, reliable QoS depth 10):
  /joint_states      sensor_msgs/JointState     measured q, dq, tau of panda_joint1..7
  /clock             rosgraph_msgs/Clock        simulation time (use_sim_time for other nodes)
  /sim/tray_pose     geometry_msgs/PoseStamped  tray pose, frame 'world' (robot base)
  /sim/object_pose   geometry_msgs/PoseStamped  object pose, frame 'tray'
  /sim/slip          std_msgs/Float64           object displacement on the tray since reset [m]
Subscribes:
  joint_command      trajectory_msgs/JointTrajectory with one point (q, dq, ddq) for all 7 joints
Services:
  ~/reset            std_srvs/Trigger           put robot and object back to the start
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/sim_bridge.yaml):
  object             object name or YAML path (default 'cube')
  start              start configuration 'center' or 'left' (default 'center')
  sync               lockstep: each joint_command advances one control period (default false)
  joint_state_rate   [Hz] /joint_states rate, capped at one per control period (default 500)
  command_timeout    [s] real-time mode: brake to rest when the last command is older (default 0.1)
  brake_acceleration_scale  fraction of the joint acceleration limits used to brake (default 0.5)
"""


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog="sim_bridge", description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser.parse_args(remove_ros_args(["sim_bridge", *argv])[1:])


def brake_target(q: np.ndarray, dq: np.ndarray, a_max: np.ndarray, period: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One control period of synchronised braking from the target (q, dq).

    All joints decelerate together (the joint-space direction is kept) so that the joint that
    needs longest stops at its acceleration bound ``a_max``; returns (q_next, dq_next, ddq).
    """
    t_stop = float(np.max(np.abs(dq) / a_max))
    if t_stop <= period:
        dq_next = np.zeros_like(dq)
    else:
        dq_next = dq * (1.0 - period / t_stop)
    ddq = (dq_next - dq) / period
    q_next = q + 0.5 * period * (dq + dq_next)
    return q_next, dq_next, ddq


def _run_node(args: argparse.Namespace, ros_argv: list[str]) -> int:
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock as ClockMsg
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes.conversions import (
        joint_trajectory_to_command,
        sec_to_time,
        to_joint_state,
        to_pose_stamped,
    )
    from sim_bridge.simulator import Simulator, StepResult

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class SimBridge(Node):
        def __init__(self) -> None:
            super().__init__("sim_bridge")

            def desc(text: str, lo: float | None = None) -> ParameterDescriptor:
                d = ParameterDescriptor(description=text)
                if lo is not None:
                    d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=1e9)]
                return d

            obj = str(self.declare_parameter("object", "cube", desc("object name or YAML path")).value)
            self.start = str(self.declare_parameter("start", "center", desc("'center' or 'left'")).value)
            self.sync = bool(self.declare_parameter("sync", False, desc("lockstep mode")).value)
            rate = float(self.declare_parameter(
                "joint_state_rate", 500.0, desc("[Hz] /joint_states rate", 1e-3)).value)
            self.timeout = float(self.declare_parameter(
                "command_timeout", 0.1, desc("[s] brake when the last command is older", 0.0)).value)
            brake = float(self.declare_parameter(
                "brake_acceleration_scale", 0.5, desc("fraction of the acceleration limits", 1e-3)).value)

            self.sim = Simulator(object=obj)
            self.names = list(self.sim.panda_cfg.joint_names)
            self.period = self.sim.config.control_period
            self.a_brake = brake * np.asarray(self.sim.panda_cfg.limits.acceleration, dtype=np.float64)
            self.js_every = max(1, round((1.0 / self.period) / rate))
            if rate > 1.0 / self.period:
                self.get_logger().info(
                    f"joint_state_rate {rate:g} Hz capped at one per control period "
                    f"({1.0 / self.period:g} Hz) in this version")

            self.pub_js = self.create_publisher(JointState, "/joint_states", qos)
            self.pub_clock = self.create_publisher(ClockMsg, "/clock", qos)
            self.pub_tray = self.create_publisher(PoseStamped, "/sim/tray_pose", qos)
            self.pub_obj = self.create_publisher(PoseStamped, "/sim/object_pose", qos)
            self.pub_slip = self.create_publisher(Float64, "/sim/slip", qos)
            self.create_subscription(JointTrajectory, "joint_command", self.on_command, qos)
            self.create_service(Trigger, "~/reset", self.on_reset)

            self.t_offset = 0.0  # [s] simulation time before the last reset (the clock never goes back)
            self.n_steps = 0
            self.n_dropped = 0
            self._wall_stamp_warned = False
            self.res = self._reset()
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            if self.sync:
                self.idle = True  # republish the state until the first command
                self.create_timer(0.5, self.on_idle, clock=steady)
            else:
                self.create_timer(self.period, self.on_tick, clock=steady)
            self.get_logger().info(
                f"sim_bridge: object '{self.sim.object.name}', start '{self.start}', "
                f"{'sync (lockstep)' if self.sync else 'real-time'} mode, control period {self.period:g} s")

        # ------------------------------------------------------------ state
        def now(self) -> float:
            """[s] the published simulation clock."""
            return self.t_offset + self.sim.time

        def _reset(self) -> StepResult:
            self.t_offset += self.sim.time
            res = self.sim.reset(start=self.start)
            self.q_t = res.q.copy()  # the target the simulator tracks now
            self.dq_t = np.zeros_like(res.q)
            self.pending: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
            self.last_cmd_time = -math.inf  # [s] sim-clock stamp of the last command
            self.publish(res, joint_states=True)
            return res

        def publish(self, res: StepResult, joint_states: bool) -> None:
            t = sec_to_time(self.now())
            self.pub_clock.publish(ClockMsg(clock=t))
            if joint_states:
                self.pub_js.publish(to_joint_state(res.q, res.dq, t, self.names, effort=res.tau))
            self.pub_tray.publish(to_pose_stamped(res.tray_pos, res.tray_quat, "world", t))
            self.pub_obj.publish(to_pose_stamped(res.object_pos, res.object_quat, "tray", t))
            self.pub_slip.publish(Float64(data=float(res.slip)))

        def advance(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
            try:
                self.res = self.sim.step((q, dq, ddq))
            except CvmpcError as exc:  # validated already; keep running whatever happens
                self.get_logger().warning(f"step failed: {exc}", throttle_duration_sec=1.0)
                return
            self.q_t, self.dq_t = q, dq
            self.n_steps += 1
            self.publish(self.res, joint_states=self.sync or self.n_steps % self.js_every == 0)

        # ------------------------------------------------------------ callbacks
        def on_command(self, msg: JointTrajectory) -> None:
            try:
                q, dq, ddq, stamp = joint_trajectory_to_command(msg, self.names)
            except CvmpcError as exc:
                self.n_dropped += 1
                self.get_logger().warning(
                    f"dropped joint_command ({self.n_dropped} so far): {exc}", throttle_duration_sec=2.0)
                return
            if self.sync:
                self.idle = False
                self.advance(q, dq, ddq)
                return
            now = self.now()
            if stamp == 0.0 or stamp > now + 1.0:
                if stamp != 0.0 and not self._wall_stamp_warned:
                    self._wall_stamp_warned = True
                    self.get_logger().warning(
                        f"joint_command stamped {stamp:.3f} s, ahead of the simulation clock "
                        f"{now:.3f} s (use_sim_time?): timing commands by their arrival instead")
                stamp = now
            self.pending = (q, dq, ddq)
            self.last_cmd_time = stamp

        def on_tick(self) -> None:
            if self.pending is not None:
                cmd = self.pending
                self.pending = None
                self.advance(*cmd)
            elif self.now() - self.last_cmd_time <= self.timeout:
                self.advance(self.q_t + self.period * self.dq_t, self.dq_t, np.zeros_like(self.dq_t))
            else:
                self.advance(*brake_target(self.q_t, self.dq_t, self.a_brake, self.period))

        def on_idle(self) -> None:
            if self.idle:
                self.publish(self.res, joint_states=True)

        def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                self.res = self._reset()
            except CvmpcError as exc:
                response.success, response.message = False, str(exc)
                return response
            self.idle = True
            response.success = True
            response.message = f"reset to '{self.start}' at t = {self.now():.3f} s"
            self.get_logger().info(response.message)
            return response

    return spin_node("sim_bridge", SimBridge, ros_argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros sim_bridge`` / ``python -m sim_bridge.node``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(args, ["sim_bridge", *argv])


if __name__ == "__main__":
    sys.exit(main())
