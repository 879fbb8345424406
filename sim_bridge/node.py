"""``sim_bridge``: the ROS 2 node that owns the MuJoCo simulator of the waiter scene.

It plays the role of the real Panda and its ``joint_trajectory_controller`` (JTC): it executes the
``trajectory_msgs/JointTrajectory`` messages of ``joint_command`` exactly as a stock ROS 2 Jazzy
JTC does (:class:`sim_bridge.jtc.TrajectoryExecutor`: JTC's validation and rejection reasons, a new
message replaces the running trajectory at the next 1 kHz update, the spline from the point
before it, hold after the last point, ``cmd_timeout``), and publishes the measured joint state, the
simulation clock and the ground truth of the tray and the object. All stamps are *robot* time (the
``/clock`` it publishes; the controller times itself by the joint states' stamps, other nodes may
use ``use_sim_time:=true``): it starts at :data:`sim_bridge.simulator.CLOCK_START` (a JTC reads a
zero stamp as "now") and never runs backwards: ``~/reset`` restarts the simulator and the executor
(holding the start configuration) and, if the simulation ran since the last reset, the published
time jumps to the next multiple of ``RESET_CLOCK_GRID`` (100 s) at least ``RESET_GAP`` (0.1 s)
ahead. A stamped trajectory still in flight from before the reset (its first point more than half
the gap before it) is told apart and ignored, not judged against the new clock — the robot was
moved under it. And every episode after a reset starts at a round clock value that does not depend
on how long the one before ran (how many periods a controller answered while braking is a matter of
process timing): the emulated JTC and a controller compute with absolute clock times, whose
rounding differs from one offset to the next at 1e-16, which an MPC can amplify; with the same
clock values a lockstep run repeats bit for bit (the goals of ``cvmpc demo`` start at 101, 201,
301, ... s while each runs under 99.9 s). Such a jump is over a second (unless an episode ended
within a second below a multiple of 100 s), so a controller starts a new time grid at the reset
state (:mod:`cvmpc_ros.control.loop`). A message is validated against the
simulation clock at its arrival; a rejected one is logged with JTC's reason and counted on
``/diagnostics``.

Modes (parameter ``sync``):

* real time (default): a thread paced by the monotonic clock at ``joint_state_rate`` (500 Hz:
  every 2 ms) advances the physics (1 kHz steps, the executor updated at each) to the wall clock
  (a bridge that falls more than 0.1 s behind lets the simulation clock slow down instead of
  jumping) and publishes ``/joint_states`` each tick, ``/clock`` at ``clock_rate``. A message is
  handed to the executor on arrival and taken at the next update; after its last point the
  executor holds it.
* sync (lockstep): every valid message is handed to the executor, then exactly one control period
  is simulated and the state is published once (as the in-process evaluation,
  :func:`cvmpc_ros.evaluation.episode.run_episode`, does); a rejected message advances nothing.
  Until the first valid message (and again after a reset) the current state is republished at
  2 Hz with an unchanged stamp so that a lockstep controller can start; a controller should
  answer each new stamp once.

Ground truth (``/sim/tray_pose``, ``/sim/object_pose``, ``/sim/slip``) is published once per control
period, ``/sim/markers`` (tray, object, goal of the last ``/goal_pose``) at ``marker_rate``, and
``/diagnostics`` (the executor's counters: messages received, rejected with the last reason,
replaced, command timeouts; real-time lag) at 1 Hz.

QoS: every topic is reliable, keep-last depth 10 (simpler than the sensor-data profile, and it
matches any subscriber).

Topics, services and parameters are listed in :data:`HELP` (``sim_bridge --help``) and in
``config/sim_bridge.yaml``.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np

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
                     last reason), replaced, command timeouts; 1 Hz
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

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def rejection_kind(reason: str) -> str:
    """A rejection reason without its numbers: a new kind of rejection is always logged, repeats of
    one kind (whatever their stamps or values) are throttled."""
    return _NUMBER.sub("#", reason)


#: [s] the least jump of the robot clock at a ~/reset after motion: a trajectory whose first point
#: lies more than half of it before the reset was computed before it and is ignored
RESET_GAP = 0.1
#: [s] a ~/reset after motion puts the robot clock on the next multiple of this (at least RESET_GAP
#: ahead), so that every episode after a reset starts at the same round clock value whatever the
#: one before it left (how many periods the controller answered while braking depends on process
#: timing): the JTC's and the controller's absolute clock times then round alike from one run to
#: the next, and a lockstep run repeats bit for bit
RESET_CLOCK_GRID = 100.0


def offset_after_reset(t_offset: float, sim_time: float) -> float:
    """[s] The robot clock at a ``~/reset`` minus ``CLOCK_START``, from ``t_offset``, the same at the
    previous reset, and ``sim_time``, the simulated time since it: unchanged if the simulation has
    not run (nothing to tell apart), else the next multiple of :data:`RESET_CLOCK_GRID` at least
    :data:`RESET_GAP` ahead of the clock now."""
    if sim_time <= 0.0:
        return t_offset
    return math.ceil((t_offset + sim_time + RESET_GAP) / RESET_CLOCK_GRID) * RESET_CLOCK_GRID


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog="sim_bridge", description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser.parse_args(remove_ros_args(["sim_bridge", *argv])[1:])


def _run_node(args: argparse.Namespace, ros_argv: list[str]) -> int:
    from diagnostic_msgs.msg import DiagnosticArray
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
    from visualization_msgs.msg import MarkerArray

    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes.conversions import (
        MarkerSpec,
        joint_trajectory_msg_to_raw,
        pose_stamped_to_arrays,
        sec_to_time,
        to_diagnostic_array,
        to_joint_state,
        to_marker_array,
        to_pose_stamped,
    )
    from cvmpc_ros.robot.config import load_robot_config
    from sim_bridge.jtc import JtcConfig, OnClock, TrajectoryExecutor, TrajectoryRejected
    from sim_bridge.markers import GOAL_ID, scene_markers
    from sim_bridge.simulator import CLOCK_START, Simulator, StepResult
    from sim_bridge.tracking import check_mode

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class SimBridge(Node):
        def __init__(self) -> None:
            super().__init__("sim_bridge")

            def desc(text: str, lo: float | None = None, hi: float = 1e9) -> ParameterDescriptor:
                d = ParameterDescriptor(description=text)
                if lo is not None:
                    d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
                return d

            robot = str(self.declare_parameter(
                "robot", "panda", desc("robot profile: a name of config/robots/ or a YAML path")).value)
            arm_prefix = str(self.declare_parameter(
                "arm_prefix", "", desc("joint name prefix ('': the profile's, panda_ / fr3_)")).value)
            obj = str(self.declare_parameter("object", "cube", desc("object name or YAML path")).value)
            self.start = str(self.declare_parameter("start", "center", desc("'center' or 'left'")).value)
            self.sync = bool(self.declare_parameter("sync", False, desc("lockstep mode")).value)
            tracking = str(self.declare_parameter(
                "tracking", "computed_torque", desc("joint controller: 'computed_torque' or 'franka_pid'")).value)
            from_desired = bool(self.declare_parameter(
                "interpolate_from_desired_state", True,
                desc("JTC: splice new trajectories onto the desired state (else the measured one)")).value)
            nonzero_end = bool(self.declare_parameter(
                "allow_nonzero_velocity_at_trajectory_end", False,
                desc("JTC: accept a last point with velocity")).value)
            cmd_timeout = float(self.declare_parameter(
                "cmd_timeout", 0.0, desc("[s] JTC: hold the measured position this long after the last "
                                         "point (0: off)", 0.0)).value)
            rate = float(self.declare_parameter(
                "joint_state_rate", 500.0, desc("[Hz] /joint_states rate (real time)", 1.0, 1000.0)).value)
            marker_rate = float(self.declare_parameter(
                "marker_rate", 10.0, desc("[Hz] /sim/markers rate", 0.1, 1000.0)).value)
            clock_rate = float(self.declare_parameter(
                "clock_rate", 100.0, desc("[Hz] real time: /clock rate, at most joint_state_rate", 1.0, 1000.0)).value)
            check_mode(tracking, field="tracking")  # before the (slow) simulator is built
            robot_cfg = load_robot_config(robot, arm_prefix=arm_prefix or None)

            self.sim = Simulator(object=obj, robot=robot_cfg, tracking=tracking)
            self.names = list(self.sim.panda_cfg.joint_names)
            self.period = self.sim.config.control_period
            self.h = self.sim.physics.timestep
            self.jtc = TrajectoryExecutor(JtcConfig(
                joint_names=tuple(self.names), update_period=self.h,
                interpolate_from_desired_state=from_desired,
                allow_nonzero_velocity_at_trajectory_end=nonzero_end, cmd_timeout=cmd_timeout))
            #: [s] robot clock of the last reset that moved the clock (None: none yet): a stamped
            #: trajectory whose first point lies more than RESET_GAP / 2 before it is ignored
            self.reset_at: float | None = None
            #: [s] robot clock of the last reset minus CLOCK_START: 0 or a multiple of RESET_CLOCK_GRID
            #: (the clock never goes back)
            self.t_offset = 0.0
            self.clocked = OnClock(self.jtc, CLOCK_START)
            self.max_catchup = max(1, round(0.1 / self.h))  #: [steps] beyond this the sim clock slows down
            self.marker_every = max(1, round(1.0 / (marker_rate * self.h)))  #: [steps]
            self.marker_periods = max(1, round(self.marker_every / self.sim.substeps))  #: sync: [periods]
            tsz = self.sim.panda_cfg.tray.size
            self.tray_size = (float(tsz[0]), float(tsz[1]), float(tsz[2]))
            self.goal: np.ndarray | None = None

            self.pub_js = self.create_publisher(JointState, "/joint_states", qos)
            self.pub_clock = self.create_publisher(ClockMsg, "/clock", qos)
            self.pub_tray = self.create_publisher(PoseStamped, "/sim/tray_pose", qos)
            self.pub_obj = self.create_publisher(PoseStamped, "/sim/object_pose", qos)
            self.pub_slip = self.create_publisher(Float64, "/sim/slip", qos)
            self.pub_markers = self.create_publisher(MarkerArray, "/sim/markers", qos)
            self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
            self.create_subscription(JointTrajectory, "joint_command", self.on_command, qos)
            self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, qos)
            self.create_service(Trigger, "~/reset", self.on_reset)

            self.steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.lock = threading.Lock()  #: simulator + executor: real-time thread vs callbacks
            self.running = True
            self.clock_every = max(1, round(rate / clock_rate))  #: publish /clock every k-th tick
            self.n_ticks = 0
            self.lag_steps = 0  # physics steps given up to stay near real time (the sim clock slowed)
            self._last_kind = ""  # kind of the last logged rejection
            self.idle = True  # sync: republish the state until the first valid command
            self.res = self._reset()
            if self.sync:
                self.create_timer(0.5, self.on_idle, clock=self.steady)
            else:
                # The 500 Hz loop runs in its own thread, paced by the monotonic clock: a 2 ms rclpy
                # timer costs about a third of a core in executor overhead alone on this machine.
                # The executor thread keeps the commands, goals and services.
                self.tick_period = 1.0 / rate
                self.rt_thread = threading.Thread(target=self.run_real_time, name="sim_bridge_rt", daemon=True)
                self.rt_thread.start()
            self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
            self.get_logger().info(
                f"sim_bridge: object '{self.sim.object.name}', start '{self.start}', tracking '{tracking}', "
                f"{'sync (lockstep)' if self.sync else f'real-time, {rate:g} Hz states'}"
                f", control period {self.period:g} s, JTC at {1.0 / self.h:g} Hz "
                f"(interpolate_from_desired_state {str(from_desired).lower()}, cmd_timeout {cmd_timeout:g} s)")

        # ------------------------------------------------------------ state
        def now(self) -> float:
            """[s] the published robot clock (also the executor's)."""
            return CLOCK_START + self.t_offset + self.sim.time

        def wall(self) -> float:
            return time.monotonic()

        def _reset(self) -> StepResult:
            # after motion the clock jumps to the next RESET_CLOCK_GRID multiple, at least RESET_GAP
            # ahead: the first state after it carries a new stamp, a message still in flight from
            # before it (its first point more than half the gap before the reset) is told apart and
            # dropped — the robot was moved under it — and the episode starts at a round clock value
            offset = offset_after_reset(self.t_offset, self.sim.time)
            if offset != self.t_offset:
                self.t_offset, self.reset_at = offset, CLOCK_START + offset
            res = self.sim.reset(start=self.start)
            self.clocked.offset = CLOCK_START + self.t_offset
            self.jtc.reset(res.q, self.now())  # holding the start, nothing pending
            self.wall0 = self.wall()
            self.res = res
            self.publish(res, truth=True)
            return res

        def steps(self) -> int:
            """Physics steps since the last reset."""
            return round(self.sim.time / self.h)

        def publish(self, res: StepResult, truth: bool, clock: bool = True) -> None:
            t = sec_to_time(self.now())
            if clock:
                self.pub_clock.publish(ClockMsg(clock=t))
            self.pub_js.publish(to_joint_state(res.q, res.dq, t, self.names, effort=res.tau))
            if truth:
                self.pub_tray.publish(to_pose_stamped(res.tray_pos, res.tray_quat, "world", t))
                self.pub_obj.publish(to_pose_stamped(res.object_pos, res.object_quat, "tray", t))
                self.pub_slip.publish(Float64(data=float(res.slip)))

        def publish_markers(self) -> None:
            specs = [MarkerSpec(*m) for m in scene_markers(self.res, self.tray_size, self.sim.object, self.goal)]
            self.pub_markers.publish(to_marker_array(specs, "world", sec_to_time(self.now()), "sim_bridge",
                                                     delete_ids=() if self.goal is not None else (GOAL_ID,)))

        def publish_diagnostics(self) -> None:
            with self.lock:
                st = self.jtc.stats
                values = {"mode": "sync" if self.sync else "real-time", "tracking": self.sim.tracking,
                          "received": st.received, "rejected": st.rejected, "replaced": st.replaced,
                          "timeouts": st.timeouts, "ignored_before_reset": st.ignored,
                          "last_rejection": st.last_rejection,
                          "holding": self.jtc.holding, "lag_ms": self.lag_steps * self.h * 1e3,
                          "sim_time": f"{self.now():.3f}"}
                stamp = sec_to_time(self.now())
            self.pub_diag.publish(to_diagnostic_array(
                f"{self.get_name()}: simulated robot", "ok", "running", values,
                stamp=stamp, hardware_id=f"{self.sim.panda_cfg.name}-sim"))

        # ------------------------------------------------------------ callbacks
        def on_command(self, msg: JointTrajectory) -> None:
            raw = joint_trajectory_msg_to_raw(msg)
            with self.lock:
                try:  # taken at the next update (JTC)
                    not_before = None if self.reset_at is None else self.reset_at - RESET_GAP / 2
                    taken = self.jtc.receive(raw, now=self.now(), not_before=not_before)
                except TrajectoryRejected as exc:
                    self._log_rejection(exc.reason)
                    return
                if not taken:
                    self.get_logger().info("joint_command computed before the last ~/reset: ignored",
                                           throttle_duration_sec=1.0)
                    return
                if self.sync:
                    self.idle = False
                    self.step_sync()

        def _log_rejection(self, reason: str) -> None:
            text = f"joint_command rejected ({self.jtc.stats.rejected} so far): {reason}"
            kind = rejection_kind(reason)
            if kind != self._last_kind:  # a new kind of rejection: always in the log
                self._last_kind = kind
                self.get_logger().warning(text)
            else:
                self.get_logger().warning(text, throttle_duration_sec=2.0)

        def step_sync(self) -> None:
            """Lockstep: one control period of the executor, then the state (caller holds the lock)."""
            try:
                self.res = self.sim.follow(self.clocked, self.sim.substeps)
            except CvmpcError as exc:  # validated already; keep running whatever happens
                self.get_logger().warning(f"step failed: {exc}", throttle_duration_sec=1.0)
                return
            self.publish(self.res, truth=True)
            if round(self.sim.time / self.period) % self.marker_periods == 0:
                self.publish_markers()

        def shutting_down(self) -> bool:
            return not self.running or not self.context.ok()

        def run_real_time(self) -> None:
            """Real time: every tick_period, advance the physics to the wall clock and publish."""
            next_t = time.monotonic()
            while not self.shutting_down():
                next_t += self.tick_period
                delay = next_t - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
                elif delay < -0.1:  # far behind (the machine stalled): restart the pacing
                    next_t = time.monotonic()
                try:
                    with self.lock:
                        if self.shutting_down():
                            break
                        self.on_tick()
                except Exception as exc:  # keep the simulated robot alive whatever happens
                    if self.shutting_down():  # Ctrl-C: the context went away under the publishers
                        break
                    self.get_logger().error(f"real-time tick failed: {exc!r}", throttle_duration_sec=1.0)

        def on_tick(self) -> None:
            """Advance the physics to the wall clock and publish the state (caller holds the lock)."""
            before = self.steps()
            n = int((self.wall() - self.wall0) / self.h) - before
            if n <= 0:
                return
            if n > self.max_catchup:  # far behind: slow the simulation clock down instead of jumping
                self.lag_steps += n - self.max_catchup
                self.wall0 += (n - self.max_catchup) * self.h
                n = self.max_catchup
            try:
                self.res = self.sim.follow(self.clocked, n)
            except CvmpcError as exc:
                self.get_logger().warning(f"step failed: {exc}", throttle_duration_sec=1.0)
                return
            after = self.steps()
            period_steps = self.sim.substeps
            self.n_ticks += 1
            self.publish(self.res, truth=after // period_steps != before // period_steps,
                         clock=self.n_ticks % self.clock_every == 0)
            if after // self.marker_every != before // self.marker_every:
                self.publish_markers()

        def on_goal(self, msg: PoseStamped) -> None:
            try:
                self.goal = pose_stamped_to_arrays(msg)[0]
            except CvmpcError:
                return  # the controller reports bad goals; nothing to show

        def on_idle(self) -> None:
            if self.idle:
                with self.lock:
                    self.publish(self.res, truth=True)

        def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                with self.lock:
                    self.res = self._reset()
                    self.idle = True
            except CvmpcError as exc:
                response.success, response.message = False, str(exc)
                return response
            response.success = True
            response.message = f"reset to '{self.start}' at t = {self.now():.3f} s"
            self.get_logger().info(response.message)
            return response

    def stop(node: SimBridge) -> None:
        node.running = False
        thread = getattr(node, "rt_thread", None)
        if thread is not None:
            thread.join(timeout=1.0)

    return spin_node("sim_bridge", SimBridge, ros_argv, on_exit=stop)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros sim_bridge`` / ``python -m sim_bridge.node``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.

    Returns:
        0, or 2 for a bad parameter (one line on stderr).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(args, ["sim_bridge", *argv])


if __name__ == "__main__":
    sys.exit(main())
