"""``sim_bridge``: the ROS 2 node that owns the lockstep MuJoCo simulator of the waiter scene.

It plays the role of the real Panda: it takes one-point joint commands (q, dq, ddq) on
``joint_command`` and publishes the measured joint state, the simulation clock and the ground
truth of the tray and the object. All stamps are *simulation* time (the ``/clock`` it publishes;
run other nodes with ``use_sim_time:=true``). The clock never runs backwards: ``~/reset`` restarts
the simulator but the published time keeps counting from where it was.

Modes (parameter ``sync``):

* real time (default): a thread paced by the monotonic clock at ``joint_state_rate`` (500 Hz:
  every 2 ms) advances the physics to the wall clock (1 kHz steps; a bridge that falls more than
  0.1 s behind lets the simulation clock slow down instead of jumping) and publishes
  ``/joint_states`` each tick, ``/clock`` at ``clock_rate``. Commands are interpolated to 1 kHz
  within the joint velocity, acceleration and jerk limits (quintic segments, ruckig beyond the
  limits) on a phase-locked grid of control periods (:mod:`sim_bridge.command_stream`): a period
  without a command coasts; a command that missed its boundary runs over the rest of its period;
  when the newest command is older than ``command_timeout`` (its header stamp, in simulation
  time, against the simulation clock; an unstamped command or one stamped far ahead of the
  simulation clock — a wall-clock stamp —
  counts from when it was received) the bridge *brakes*: a jerk-limited stop, all joints
  together, at ``brake_acceleration_scale`` of the joint acceleration limits.
* sync (lockstep): every valid command advances exactly one control period (the interpolation
  of real time from the current target to the command, or with ``interpolation: hold`` the in-process evaluation's
  held-acceleration interpolation of :meth:`Simulator.step`, for bit-exact experiments), then the
  state is published once. Until the first command (and again after a reset) the current state
  is republished at 2 Hz with an unchanged stamp so that a lockstep controller can start; a
  controller should answer each new stamp once.

Ground truth (``/sim/tray_pose``, ``/sim/object_pose``, ``/sim/slip``) is published once per control
period, ``/sim/markers`` (tray, object, goal of the last ``/goal_pose``) at ``marker_rate``, and
``/diagnostics`` (the command stream's counters: commands consumed, periods coasted, commands
dropped, phase corrections, brakes, real-time lag) at 1 Hz.

QoS: every topic is reliable, keep-last depth 10 (simpler than the sensor-data profile, and it
matches any subscriber).

Topics, services and parameters are listed in :data:`HELP` (``sim_bridge --help``) and in
``config/sim_bridge.yaml``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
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
  /sim/markers       visualization_msgs/MarkerArray  tray, object and goal for RViz, frame 'world'
  /diagnostics       diagnostic_msgs/DiagnosticArray  command-stream counters, 1 Hz
Subscribes:
  joint_command      trajectory_msgs/JointTrajectory with one point (q, dq, ddq) for all 7 joints
  /goal_pose         geometry_msgs/PoseStamped  only shown as a marker
Services:
  ~/reset            std_srvs/Trigger           put robot and object back to the start
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/sim_bridge.yaml):
  object             object name or YAML path (default 'cube')
  start              start configuration 'center' or 'left' (default 'center')
  sync               lockstep: each joint_command advances one control period (default false)
  joint_state_rate   [Hz] real time: /joint_states and /clock rate, 1..1000 (default 500);
                     sync: one state per command
  command_timeout    [s] real-time mode: brake to rest when the last command is older (default 0.1)
  brake_acceleration_scale  fraction of the joint acceleration limits used to brake (default 0.5)
  interpolation      sync mode: 'ruckig' (jerk-limited, default) or 'hold' (the in-process
                     evaluation's held acceleration, bit-exact); real time always uses ruckig
  marker_rate        [Hz] /sim/markers rate (default 10)
  command_convention how the commands were integrated: 'semi_implicit' (default, this package's
                     controllers: dq is the period's average velocity) or 'exact' (the state at
                     the command's time)
  clock_rate         [Hz] real time: /clock rate, at most joint_state_rate (default 100; every
                     subscriber with use_sim_time handles each /clock message)
"""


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

    from cvmpc_ros.errors import ConfigError, CvmpcError
    from cvmpc_ros.nodes.conversions import (
        MarkerSpec,
        joint_trajectory_to_command,
        pose_stamped_to_arrays,
        sec_to_time,
        to_diagnostic_array,
        to_joint_state,
        to_marker_array,
        to_pose_stamped,
    )
    from sim_bridge.command_stream import CommandStream, StreamConfig
    from sim_bridge.interpolator import InterpolatorLimits, JointInterpolator, velocity_lead
    from sim_bridge.markers import GOAL_ID, scene_markers
    from sim_bridge.simulator import Simulator, StepResult

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class SimBridge(Node):
        def __init__(self) -> None:
            super().__init__("sim_bridge")

            def desc(text: str, lo: float | None = None, hi: float = 1e9) -> ParameterDescriptor:
                d = ParameterDescriptor(description=text)
                if lo is not None:
                    d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
                return d

            obj = str(self.declare_parameter("object", "cube", desc("object name or YAML path")).value)
            self.start = str(self.declare_parameter("start", "center", desc("'center' or 'left'")).value)
            self.sync = bool(self.declare_parameter("sync", False, desc("lockstep mode")).value)
            rate = float(self.declare_parameter(
                "joint_state_rate", 500.0, desc("[Hz] /joint_states rate (real time)", 1.0, 1000.0)).value)
            timeout = float(self.declare_parameter(
                "command_timeout", 0.1, desc("[s] brake when the last command is older", 0.0)).value)
            brake = float(self.declare_parameter(
                "brake_acceleration_scale", 0.5, desc("fraction of the acceleration limits", 1e-3, 1.0)).value)
            self.interpolation = str(self.declare_parameter(
                "interpolation", "ruckig", desc("sync mode: 'ruckig' or 'hold'")).value)
            marker_rate = float(self.declare_parameter(
                "marker_rate", 10.0, desc("[Hz] /sim/markers rate", 0.1, 1000.0)).value)
            convention = str(self.declare_parameter(
                "command_convention", "semi_implicit",
                desc("how commands were integrated: 'semi_implicit' (this package's controllers) or 'exact'")).value)
            clock_rate = float(self.declare_parameter(
                "clock_rate", 100.0, desc("[Hz] real time: /clock rate, at most joint_state_rate", 1.0, 1000.0)).value)
            if self.interpolation not in ("ruckig", "hold"):
                raise ConfigError(f"interpolation must be 'ruckig' or 'hold', got '{self.interpolation}'",
                                  field="interpolation")
            if self.interpolation == "hold" and not self.sync:
                raise ConfigError("interpolation 'hold' needs sync mode (real time always uses ruckig)",
                                  field="interpolation")

            self.sim = Simulator(object=obj)
            self.names = list(self.sim.panda_cfg.joint_names)
            self.period = self.sim.config.control_period
            self.h = self.sim.physics.timestep
            lim = self.sim.panda_cfg.limits
            interp = JointInterpolator(
                InterpolatorLimits(np.asarray(lim.velocity), np.asarray(lim.acceleration), np.asarray(lim.jerk)),
                self.h, brake_acceleration_scale=brake,
                velocity_lead=velocity_lead(convention, self.sim.config.control_period))
            self.stream = CommandStream(interp, StreamConfig(period_steps=self.sim.substeps, timestep=self.h,
                                                             timeout=timeout))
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
            self.lock = threading.Lock()  #: simulator + command stream: real-time thread vs callbacks
            self.running = True
            self.clock_every = max(1, round(rate / clock_rate))  #: publish /clock every k-th tick
            self.n_ticks = 0
            self.t_offset = 0.0  # [s] simulation time before the last reset (the clock never goes back)
            self.n_dropped = 0  # invalid commands
            self.lag_steps = 0  # physics steps given up to stay near real time (the sim clock slowed)
            self._wall_stamp_warned = False
            self.res = self._reset()
            if self.sync:
                self.idle = True  # republish the state until the first command
                self.create_timer(0.5, self.on_idle, clock=self.steady)
            else:
                # The 500 Hz loop runs in its own thread, paced by the monotonic clock: a 2 ms rclpy
                # timer costs about a third of a core in executor overhead alone on this machine.
                # The executor thread keeps the 50 Hz commands, goals and services.
                self.tick_period = 1.0 / rate
                self.rt_thread = threading.Thread(target=self.run_real_time, name="sim_bridge_rt", daemon=True)
                self.rt_thread.start()
            self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
            self.get_logger().info(
                f"sim_bridge: object '{self.sim.object.name}', start '{self.start}', "
                f"{'sync (lockstep, ' + self.interpolation + ')' if self.sync else f'real-time, {rate:g} Hz states'}"
                f", control period {self.period:g} s")

        # ------------------------------------------------------------ state
        def now(self) -> float:
            """[s] the published simulation clock."""
            return self.t_offset + self.sim.time

        def wall(self) -> float:
            return time.monotonic()

        def _reset(self) -> StepResult:
            self.t_offset += self.sim.time
            res = self.sim.reset(start=self.start)
            self.stream.reset(res.q, t0=self.t_offset)
            self.wall0 = self.wall()
            self.res = res
            self.publish(res, truth=True)
            return res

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
                self._publish_diagnostics()

        def _publish_diagnostics(self) -> None:
            st = self.stream.stats
            values = {"mode": "sync" if self.sync else "real-time", "commands": st.commands,
                      "consumed": st.consumed, "coasted": st.coasted, "gaps": st.gaps, "dropped_full_queue": st.dropped,
                      "dropped_invalid": self.n_dropped, "infeasible": st.infeasible,
                      "phase_shifts": st.phase_shifts, "brakes": st.brakes,
                      "lag_ms": self.lag_steps * self.h * 1e3, "sim_time": f"{self.now():.3f}"}
            self.pub_diag.publish(to_diagnostic_array(
                f"{self.get_name()}: simulated robot", "ok", "running", values,
                stamp=sec_to_time(self.now()), hardware_id="panda-sim"))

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
                self.step_sync(q, dq, ddq)
                return
            now = self.now()
            if stamp > now + 1.0 and not self._wall_stamp_warned:
                self._wall_stamp_warned = True
                self.get_logger().warning(
                    f"joint_command stamped {stamp:.3f} s, ahead of the simulation clock "
                    f"{now:.3f} s (use_sim_time?): timing commands by their arrival instead")
            with self.lock:
                self.stream.push(q, dq, ddq, stamp)

        def step_sync(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
            try:
                if self.interpolation == "hold":
                    self.res = self.sim.step((q, dq, ddq))
                else:
                    interp = self.stream.interp
                    if not interp.command(q, dq, ddq, self.period):
                        interp.coast()
                    self.res = self.sim.track(*interp.advance(self.sim.substeps))
            except CvmpcError as exc:  # validated already; keep running whatever happens
                self.get_logger().warning(f"step failed: {exc}", throttle_duration_sec=1.0)
                return
            self.publish(self.res, truth=True)
            if round(self.sim.time / self.period) % self.marker_periods == 0:
                self.publish_markers()

        def run_real_time(self) -> None:
            """Real time: every tick_period, advance the physics to the wall clock and publish."""
            next_t = time.monotonic()
            while self.running:
                next_t += self.tick_period
                delay = next_t - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
                elif delay < -0.1:  # far behind (the machine stalled): restart the pacing
                    next_t = time.monotonic()
                try:
                    with self.lock:
                        self.on_tick()
                except Exception as exc:  # keep the simulated robot alive whatever happens
                    self.get_logger().error(f"real-time tick failed: {exc!r}", throttle_duration_sec=1.0)

        def on_tick(self) -> None:
            """Advance the physics to the wall clock and publish the state (caller holds the lock)."""
            n = int((self.wall() - self.wall0) / self.h) - self.stream.steps
            if n <= 0:
                return
            if n > self.max_catchup:  # far behind: slow the simulation clock down instead of jumping
                self.lag_steps += n - self.max_catchup
                self.wall0 += (n - self.max_catchup) * self.h
                n = self.max_catchup
            before = self.stream.steps
            try:
                self.res = self.sim.track(*self.stream.advance(n))
            except CvmpcError as exc:
                self.get_logger().warning(f"step failed: {exc}", throttle_duration_sec=1.0)
                return
            after = self.stream.steps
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
                self.publish(self.res, truth=True)

        def on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                with self.lock:
                    self.res = self._reset()
            except CvmpcError as exc:
                response.success, response.message = False, str(exc)
                return response
            self.idle = True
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
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(args, ["sim_bridge", *argv])


if __name__ == "__main__":
    sys.exit(main())
