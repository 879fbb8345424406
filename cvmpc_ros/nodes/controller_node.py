"""``controller``: the ROS 2 node that runs a named waiter controller (MPC now, CV-MPC later).

It reads the measured joint state on ``/joint_states`` and the tray goal on ``/goal_pose`` and
publishes one-point joint targets (q, dq, ddq) on ``joint_command`` at ``rate`` Hz, plus the
commanded tray motion (``/tray/pose``, ``/tray/twist``, ``/tray/accel``; exact kinematics of the
commanded (q, dq, ddq), world frame) and ``/diagnostics`` (about 1 Hz and on every status change).

Two ways of being driven (parameter ``sync``):

* real time (default): two threads. An output thread sends one command per period of a
  steady-clock grid (1/``rate`` s), whatever the MPC is doing; the main thread plans, on a timer
  on the same grid ``output_lead`` after each send (so that no step is running when a command is
  due): one MPC step per period, from the newest joint state, for the next period whose deadline
  the step can still meet, continuing the command that goes out before it (one period of latency
  on the measured state; the MPC runs from its own target anyway). Each step also plans the next
  periods (the optimizer's next actions through the safety filter): when a step overruns, the
  output thread sends those, so the command stream has no gap
  (:mod:`cvmpc_ros.control.output_schedule`). A planned command goes out only while joint states
  keep arriving; a brake (stale states, halt, disable) goes out at the next period;
* sync (lockstep with ``sim_bridge`` in sync mode): one control step per joint state with a new
  stamp, no timer, so that slow steps still give exact experiments. While there is nothing to do
  (no goal, disabled or halted, and the target at rest) states are not answered, and the
  simulation waits; a new goal answers the newest state at once.

Status codes (diagnostics ``message`` and value ``status``), in the spirit of MoveIt Servo:

* ``idle`` — no goal (or disabled through ``~/enable``): the target is braked to rest and held;
* ``moving`` — driving the tray to the goal;
* ``reached`` — the commanded tray is within 2 cm of the goal with ||[v; w]|| < 0.02 (the
  controller keeps controlling);
* ``halted-stale-state`` — the joint states are stale (older than ``stale_timeout`` by their
  stamps against the node clock, none received for ``receive_timeout`` of steady time — the
  simulation clock stops with a dead bridge —, a configured joint missing, or non-finite values;
  in sync mode, where the simulation clock only moves with the commands, no answer to a command
  within ``receive_timeout``):
  the target is braked to rest from the last commanded target, all joints together (the
  joint-space direction is kept) at ``brake_acceleration_scale`` of the acceleration limits, through
  the safety filter
  (sync mode: stale states are not answered — the simulation only moves on commands); motion
  resumes only on fresh states *and* a goal received after the halt;
* ``halted-limit`` — the safety filter had to clamp the command at a joint position limit, or the
  controller produced no usable command: braked to rest, resumes on a new goal;
* ``rejected-goal`` — the last goal was dropped (non-finite, frame not ``world_frame``, outside the
  workspace box, or the controller disabled); the last safe behaviour is kept. It shows until the
  next status change; the reason stays in the value ``last_rejection``.

The ROS-free part (:class:`ControlLoop`: the state machine, braking, staleness, reached) is
testable without a ROS graph; the node only converts messages and owns timers and QoS.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from cvmpc_ros.control.loop import (  # noqa: F401 - re-exported for the node's users
    FUTURE_TOLERANCE,
    HALTED_LIMIT,
    HALTED_STALE,
    IDLE,
    MOVING,
    REACHED,
    REJECTED_GOAL,
    STATUSES,
    ControlLoop,
    LoopConfig,
    Tick,
)
from cvmpc_ros.nodes.runtime import spin_node

HELP = """\
A named waiter controller as a ROS 2 node (node name 'controller').

Subscribes:
  /joint_states      sensor_msgs/JointState     measured q, dq of panda_joint1..7 (best-effort,
                                                sensor-data QoS, depth 1, the newest taken once per
                                                tick; sync mode: reliable, every state)
  /goal_pose         geometry_msgs/PoseStamped  tray goal position, frame 'world' (world_frame);
                                                the orientation is not used (the tray is kept level)
Publishes:
  joint_command      trajectory_msgs/JointTrajectory  one point (q, dq, ddq) at 'rate' Hz,
                                                time_from_start 1/rate, stamped with the node clock
                                                (sync: the answered state's stamp)
  /tray/pose         geometry_msgs/PoseStamped   commanded tray pose, frame 'world'
  /tray/twist        geometry_msgs/TwistStamped  commanded tray velocity [v; w], frame 'world'
  /tray/accel        geometry_msgs/AccelStamped  commanded tray acceleration [a; alpha], frame 'world'
  /diagnostics       diagnostic_msgs/DiagnosticArray  ~1 Hz and on change: status (idle | moving |
                                                reached | halted-stale-state | halted-limit |
                                                rejected-goal), reason, last_rejection, loop rate,
                                                step time median / p95 [ms]
Services:
  ~/enable           std_srvs/SetBool   false: brake to rest and stay idle; true: wait for a goal
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/controller.yaml):
  controller         controller name of config/controllers/ or a YAML path (default 'mpc-friction')
  model              value-ensemble model path for CV-MPC, empty = shipped default (ignored by mpc-*)
  object             the object the friction model believes (default 'cube')
  mu                 friction coefficient it believes; <= 0: the object's own (default 0.0)
  rate               [Hz] control rate (default 50)
  sync               step once per joint state with a new stamp instead of a timer (default false)
  stale_timeout      [s] joint states older than this (stamp vs node clock) are stale (default 0.05;
                     real time only: in sync mode the simulation clock moves with the commands)
  receive_timeout    [s] steady time without a joint state after which they are stale (default 0.25)
  brake_acceleration_scale  fraction of the acceleration limits for a halt's stop (default 0.25)
  world_frame        frame goals must be in (default 'world')
  device             torch device (default 'cpu')
  torch_threads      torch intra-op threads (default 1)
  output_lead        [s] real time: each period's command goes out this long before the planner's
                     tick, so that no MPC step runs at a send (default 0.003)
  use_sim_time       standard ROS parameter: true with sim_bridge (its /clock stamps everything)
"""



def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog="controller", description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser.parse_args(remove_ros_args(["controller", *argv])[1:])


def _warm_up(ctl: Any, steps: int = 3) -> None:
    """A few MPC steps from the 'center' start so the first real step is not slow; then forget them."""
    q0 = ctl.panda.config.home_q("center")
    import torch

    ctl.reset(q0)
    p0 = ctl.kin.pose(torch.as_tensor(q0, dtype=ctl.dtype, device=ctl.device))[0]
    p0 = p0.detach().cpu().numpy().astype(np.float64)
    lo, hi = np.array(ctl.workspace.lower), np.array(ctl.workspace.upper)
    ctl.set_goal(np.clip(p0 + np.array([0.05, 0.05, 0.0]), lo, hi))
    for _ in range(steps):
        ctl.step(ctl.q_target, ctl.dq_target)
    ctl.q_target = ctl.dq_target = ctl.goal = None
    ctl.mppi.reset()
    ctl.safety.reset()


def _run_node(args: argparse.Namespace, ros_argv: list[str]) -> int:
    import torch
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.control.output_schedule import OutputSchedule
    from cvmpc_ros.errors import CvmpcError, InputError
    from cvmpc_ros.nodes.conversions import (
        joint_state_to_arrays,
        pose_stamped_to_arrays,
        rotation_to_quat_wxyz,
        sec_to_time,
        to_accel_stamped,
        to_diagnostic_array,
        to_joint_trajectory,
        to_pose_stamped,
        to_twist_stamped,
    )

    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class ControllerNode(Node):
        def __init__(self) -> None:
            super().__init__("controller")

            def desc(text: str, lo: float | None = None) -> ParameterDescriptor:
                d = ParameterDescriptor(description=text)
                if lo is not None:
                    d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=1e9)]
                return d

            def p(name: str, default: Any, text: str, lo: float | None = None) -> Any:
                return self.declare_parameter(name, default, desc(text, lo)).value

            name = str(p("controller", "mpc-friction", "controller name of config/controllers/ or a YAML path"))
            self.model_path = str(p("model", "", "value-ensemble model path (CV-MPC), empty = shipped default"))
            obj = str(p("object", "cube", "the object the controller believes (name or YAML path)"))
            mu = float(p("mu", 0.0, "believed friction coefficient; <= 0: the object's own"))
            self.rate = float(p("rate", 50.0, "[Hz] control rate", 1e-3))
            sync = bool(p("sync", False, "step once per joint state with a new stamp (lockstep)"))
            stale = float(p("stale_timeout", 0.05, "[s] joint-state stamp age beyond which it is stale", 0.0))
            recv = float(p("receive_timeout", 0.25, "[s] steady time without a joint state: stale", 0.0))
            brake = float(p("brake_acceleration_scale", 0.25, "fraction of the acceleration limits to stop", 1e-3))
            self.world_frame = str(p("world_frame", "world", "frame goals must be in"))
            device = str(p("device", "cpu", "torch device"))
            threads_desc = ParameterDescriptor(description="torch intra-op threads")
            threads_desc.integer_range = [IntegerRange(from_value=1, to_value=256, step=1)]
            threads = int(self.declare_parameter("torch_threads", 1, threads_desc).value)

            torch.set_num_threads(threads)
            # Denormal floats (|x| < 1e-38, e.g. decaying noise or tiny cost gradients) make some CPU
            # kernels tens of times slower: flushing them to zero halves the step's p99 on this
            # machine without changing a result that matters (test_controller checks outcomes).
            torch.set_flush_denormal(True)
            from cvmpc_ros.control.spec import load_controller_spec

            has_values = load_controller_spec(name).value_ensemble is not None
            self.ctl = make_controller(name, obj, mu=mu if mu > 0.0 else None, device=device,
                                       model=(self.model_path or None) if has_values else None)
            if self.model_path and not has_values:
                self.get_logger().info(f"parameter model '{self.model_path}' is ignored by controller '{name}'")
            dt = self.ctl.dt
            if abs(1.0 / self.rate - dt) > 1e-9:
                self.get_logger().warning(
                    f"rate {self.rate:g} Hz differs from the controller's control period {dt:g} s: "
                    f"commands are integrated over {dt:g} s but published every {1.0 / self.rate:g} s")
            _warm_up(self.ctl)
            self.names = list(self.ctl.panda.config.joint_names)
            self.loop = ControlLoop(self.ctl, LoopConfig(stale_timeout=stale, receive_timeout=recv, sync=sync,
                                                         world_frame=self.world_frame,
                                                         brake_acceleration_scale=min(brake, 1.0)))
            self.steady = Clock(clock_type=ClockType.STEADY_TIME)

            self.pub_cmd = self.create_publisher(JointTrajectory, "joint_command", reliable)
            self.pub_pose = self.create_publisher(PoseStamped, "/tray/pose", reliable)
            self.pub_twist = self.create_publisher(TwistStamped, "/tray/twist", reliable)
            self.pub_accel = self.create_publisher(AccelStamped, "/tray/accel", reliable)
            self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
            # Sensor-data QoS (best effort) matches reliable and best-effort drivers alike, with depth 1:
            # only the newest state matters, and a deeper queue would hand a step that ran long a
            # backlog of old states (stale by their stamps). Lockstep needs every state (a lost one
            # would stall the simulation), so sync subscribes reliably.
            js_qos = reliable if sync else QoSProfile(
                depth=1, reliability=qos_profile_sensor_data.reliability,
                durability=qos_profile_sensor_data.durability, history=qos_profile_sensor_data.history)
            if sync:
                self.create_subscription(JointState, "/joint_states", self.on_joint_state, js_qos)
                self._js_sub = None
            else:
                # Real time needs only the newest state, once per tick: it is *taken* from a depth-1
                # reader at the tick (a node that no executor spins) instead of waking the executor
                # for each of the bridge's 500 states a second (rclpy's per-callback overhead would
                # cost the MPC a tenth of a core).
                import rclpy

                self._reader = rclpy.create_node(f"{self.get_name()}_state_reader", context=self.context,
                                                 start_parameter_services=False, enable_rosout=False)
                self._js_sub = self._reader.create_subscription(JointState, "/joint_states", lambda _m: None,
                                                                js_qos)
            self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, reliable)
            self.create_service(SetBool, "~/enable", self.on_enable)
            self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
            if sync:
                self.create_timer(0.05, self.on_watchdog, clock=self.steady)
            else:
                self.period = 1.0 / self.rate
                self.timer = self.create_timer(self.period, self.on_timer, clock=self.steady)
                self.schedule: OutputSchedule[Tick] = OutputSchedule(clock=time.monotonic)  #: both threads
                self.grid0: float | None = None  #: [s] steady time of period 0 of the timer's grid
                self.output_lead = float(p("output_lead", 0.003,
                                           "[s] real time: each command goes out this long before the "
                                           "planner's tick", 0.0))
                if not 0.0 <= self.output_lead < self.period:
                    raise InputError(f"output_lead {self.output_lead:g} s must be in [0, {self.period:g}) s")
                self._step_s: deque[float] = deque(maxlen=20)  #: [s] the recent MPC ticks' durations
                self._last_target: int | None = None  #: the period the last MPC step was for
                self._js_lock = threading.Lock()  #: the reader is taken from both threads
                self._unread: tuple[Any, float] | None = None  #: (state, steady time taken), not yet looped
                self._newest_recv = -math.inf  #: [s] steady time the newest state was taken
                self.running = True
                sys.setswitchinterval(0.0005)  # the output thread gets the GIL within 0.5 ms
                self.out_thread = threading.Thread(target=self.run_output, name="controller_output",
                                                  daemon=True)
                self.out_thread.start()
            self._last_status = ""
            self._late_ms: deque[float] = deque(maxlen=200)  #: real time: [ms] send time - deadline, last 200
            self.get_logger().info(
                f"controller '{name}' believing '{obj}'{f' mu {mu:g}' if mu > 0 else ''}, "
                f"{'sync (a step per joint state)' if sync else f'{self.rate:g} Hz timer'}, "
                f"stale_timeout {stale:g} s, torch {device} x{threads}")

        # ------------------------------------------------------------ helpers
        def t_now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def t_steady(self) -> float:
            return self.steady.now().nanoseconds * 1e-9

        def control(self) -> None:
            try:
                tk = self.loop.tick(self.t_now(), self.t_steady())
                if tk is not None:
                    self.publish(tk)
            except Exception as exc:  # keep the node alive: no command this period (the robot brakes)
                self.get_logger().error(f"control step failed, nothing published: {exc!r}",
                                        throttle_duration_sec=1.0)
            self.status_changed()

        def publish(self, tk: Tick) -> None:
            self.send(tk)
            self.loop.published(self.t_steady(), tk)

        def send(self, tk: Tick) -> None:
            """The command and the commanded tray state on their topics (no loop bookkeeping)."""
            # never publish a non-finite value: the loop guarantees it, this asserts it
            for x in (tk.q, tk.dq, tk.ddq, tk.p, tk.R, tk.v, tk.w, tk.a, tk.alpha):
                assert np.all(np.isfinite(x)), "non-finite command"
            t = max(self.t_now(), 0.0)
            latest = self.loop.latest
            if self.loop.cfg.sync and latest is not None:
                # lockstep: the command answers the newest state, at its simulation time (the /clock
                # message of that step may not have been processed yet)
                t = latest.stamp
            elif latest is not None and 0.0 <= self.t_steady() - latest.t_recv < 0.25:
                # real time: the robot's time now, from the newest joint state's stamp (taken at most a
                # period ago); the node clock only moves when the executor gets to /clock, which it
                # does not while an MPC step runs, and a stamp that old reads as a stale command
                t = max(t, latest.stamp + (self.t_steady() - latest.t_recv))
            stamp = sec_to_time(max(t, 0.0))
            self.pub_cmd.publish(to_joint_trajectory(tk.q, tk.dq, tk.ddq, self.names, stamp=stamp,
                                                     time_from_start=1.0 / self.rate))
            wf = self.world_frame
            self.pub_pose.publish(to_pose_stamped(tk.p, rotation_to_quat_wxyz(tk.R), wf, stamp))
            self.pub_twist.publish(to_twist_stamped(tk.v, tk.w, wf, stamp))
            self.pub_accel.publish(to_accel_stamped(tk.a, tk.alpha, wf, stamp))

        def status_changed(self) -> bool:
            """Log and publish the diagnostics when the status changed; whether it did."""
            st = self.loop.status
            if st == self._last_status:
                return False
            self._last_status = st
            log = self.get_logger()
            text = f"status {st}: {self.loop.reason if st != REJECTED_GOAL else self.loop.last_rejection}"
            if st in (HALTED_STALE, HALTED_LIMIT):
                log.warning(text)
            elif st != REJECTED_GOAL:  # rejections are logged (throttled) where they happen
                log.info(text)
            self.publish_diagnostics()
            return True

        # ------------------------------------------------------------ callbacks
        def on_joint_state(self, msg: JointState, t_recv: float | None = None) -> None:
            t = self.t_steady() if t_recv is None else t_recv
            if not any(n in self.names for n in msg.name):
                return  # not this arm's state (e.g. a gripper's)
            try:
                q, dq, stamp = joint_state_to_arrays(msg, self.names)
            except CvmpcError as exc:
                self.loop.on_bad_joint_state(str(exc), t)
                self.get_logger().warning(f"invalid joint state: {exc}", throttle_duration_sec=2.0)
                new = True
            else:
                new = self.loop.last_answered is None or stamp != self.loop.last_answered
                self.loop.on_joint_state(q, dq, stamp, t)
            if not self.loop.cfg.sync:
                return  # the timer steps
            if new and self.loop.active():
                self.control()  # answer each new stamp once
            else:
                self.loop.check(self.t_now(), t)
                self.status_changed()

        def on_goal(self, msg: PoseStamped) -> None:
            try:
                pos, _quat, frame, _ = pose_stamped_to_arrays(msg)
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
            if self.loop.cfg.sync and self.loop.latest is not None and self.loop.awaiting_since is None:
                self.control()  # answer the waiting state now (the bridge is waiting for us)

        def on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
            response.message = self.loop.set_enabled(bool(request.data))
            response.success = True
            self.get_logger().info(response.message)
            if self.loop.cfg.sync and not request.data and self.loop.latest is not None \
                    and self.loop.awaiting_since is None:
                self.control()
            elif not self.loop.cfg.sync and not request.data and self.grid0 is not None:
                self.on_timer()  # plan the brake now: it supersedes the planned motion from the next period
            self.status_changed()
            return response

        def on_timer(self) -> None:
            """Real time, the planner (main thread): one tick per period. What went out since the
            last tick is booked; then the loop computes one command, for the first period whose
            deadline is ahead (``first``) — or, when the recent steps would not be done by that
            deadline, for the period after it, continuing the planned command that goes out for
            ``first`` — and the step's plan for the periods after. The output thread sends them at
            their deadlines; a step that missed its deadline anyway goes out at once if nothing went
            out for its period."""
            self.take_joint_state()
            now, ts = self.t_now(), self.t_steady()
            if now == 0.0 and self.get_parameter("use_sim_time").value:
                # no /clock yet: every stamp would read as from the future (a stale-state halt)
                self.get_logger().info("waiting for /clock (use_sim_time)", once=True)
                return
            if self.grid0 is None:
                self.grid0 = self.timer_grid_start(ts)
            sched = self.schedule
            for s in sched.take_sent():
                self.loop.published(s.t, s.cmd)
                self.loop.stats.fallbacks += s.planned
                self._late_ms.append((s.t - self.deadline(s.slot)) * 1e3)
            try:
                sent, base, after = sched.last_sent()
                due = math.floor((ts - self.deadline(0)) / self.period)  # the last period whose deadline passed
                # (a tick that lands on a deadline may miss what the output thread sends right then:
                # its command then continues the wrong one and is dropped, the plan goes on)
                first = max(sent + 1, due + 1)
                target = first
                stepping = self.loop.will_step(now, ts)
                if stepping and self.deadline(first) - ts < self.step_budget():
                    cont = sched.continuation(first)
                    if cont is not None:
                        (base, after), target = cont, first + 1
                if after is not None:
                    self.loop.rebase(after)
                if stepping and self._last_target is not None and target > self._last_target + 1:
                    self.ctl.mppi.shift(target - self._last_target - 1)  # periods the warm start skipped
                t0 = time.perf_counter()
                tk = self.loop.tick(now, ts)
                if tk is not None:
                    if tk.stepped:
                        self._step_s.append(time.perf_counter() - t0)
                        self._last_target = target
                    plan = [(tk, self.loop.target_state()), *self.loop.prepare_fallback(tk)]
                    sched.add_plan(target, plan, base=base, needs_fresh=tk.stepped)
                    if self.t_steady() >= self.deadline(target):  # too late for the output thread
                        sched.send_due(target, self.send, self.states_fresh)
            except Exception as exc:  # keep the node alive: no new command (the plan, then the bridge's stop)
                sched.clear_plans()
                self.get_logger().error(f"control step failed, nothing published: {exc!r}",
                                        throttle_duration_sec=1.0)
            self.status_changed()

        def timer_grid_start(self, ts: float) -> float:
            """[s] steady time at which the timer's current period began (``ts`` is in it)."""
            left = self.timer.time_until_next_call()
            return ts + (left * 1e-9 if left is not None else 0.0) - self.period

        def deadline(self, slot: int) -> float:
            """[s] steady time at which the output thread sends ``slot``'s command."""
            assert self.grid0 is not None
            return self.grid0 + slot * self.period - self.output_lead

        def step_budget(self) -> float:
            """[s] what an MPC tick is expected to take: the 90th percentile of the last 20, plus 1 ms
            (half a period before there are any)."""
            if not self._step_s:
                return 0.5 * self.period
            recent = sorted(self._step_s)
            return recent[min(len(recent) - 1, int(0.9 * len(recent)))] + 1e-3

        def run_output(self) -> None:
            """Output thread: at each period's deadline (``output_lead`` before the planner's tick)
            send the newest planned command for it that continues what went out before (if any)."""
            lead = self.output_lead
            while self.running:
                grid0 = self.grid0
                if grid0 is None:
                    time.sleep(0.01)
                    continue
                j = math.floor((time.monotonic() - grid0 + lead) / self.period) + 1
                time.sleep(max(grid0 + j * self.period - lead - time.monotonic(), 0.0))
                if self.schedule.sent_slot < j:  # unlocked hint; send_due checks again under its lock
                    self.schedule.send_due(j, self.send, self.states_fresh)

        def _take_newest(self) -> None:
            """Move the reader's newest joint state (if any) to ``_unread``; hold ``_js_lock``."""
            sub = self._js_sub
            assert sub is not None
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is not None:
                self._unread = (got[0], self.t_steady())
                self._newest_recv = self._unread[1]

        def take_joint_state(self) -> None:
            """Real time, main thread: the newest joint state, if one arrived since the last tick."""
            if self._js_sub is None:
                return
            with self._js_lock:
                self._take_newest()
                unread, self._unread = self._unread, None
            if unread is not None:
                self.on_joint_state(*unread)

        def states_fresh(self) -> bool:
            """Output thread: whether a joint state arrived within ``stale_timeout`` (the robot is
            alive). The main thread judges stamps; this keeps a plan from being sent after the
            states stopped while a step runs (the state is given to the loop at the next tick)."""
            with self._js_lock:
                self._take_newest()
                return self.t_steady() - self._newest_recv <= self.loop.cfg.stale_timeout

        def on_watchdog(self) -> None:
            self.loop.check(self.t_now(), self.t_steady())
            self.status_changed()

        def publish_diagnostics(self) -> None:
            level, message, values = self.loop.diagnostics(self.t_steady())
            values = {"controller": self.ctl.spec.name, **values}
            if self._late_ms:  # real time: how late after its deadline each command was handed to DDS
                lat = np.asarray(self._late_ms)
                values |= {"output_late_ms_p95": float(np.percentile(lat, 95)), "output_late_ms_max": float(lat.max())}
            self.pub_diag.publish(to_diagnostic_array(
                f"{self.get_name()}: waiter controller", level, message, values,
                stamp=sec_to_time(max(self.t_now(), 0.0)), hardware_id="panda"))

    def destroy_reader(node: Any) -> None:
        node.running = False
        reader = getattr(node, "_reader", None)
        if reader is not None:
            reader.destroy_node()

    return spin_node("controller", ControllerNode, ros_argv, on_exit=destroy_reader)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros controller`` / ``python -m cvmpc_ros.nodes.controller_node``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(args, ["controller", *argv])


if __name__ == "__main__":
    sys.exit(main())
