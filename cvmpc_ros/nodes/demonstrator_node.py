"""``demonstrator``: collects demonstration episodes through the ROS graph.

The demonstrator of the paper is the friction-constrained MPC; on the graph it is two nodes:

* a ``controller`` node with ``controller:=mpc-friction`` (and the same ``object``, ``sync`` as
  the bridge) drives the robot to whatever arrives on ``/goal_pose``;
* this node, which only *sequences* episodes and never runs the MPC itself.

With ``sim_bridge`` and ``recorder`` running, for each of ``episodes`` episodes it

1. disables the controller (``/controller/enable`` false, when that service exists) so that it
   brakes and does not chase the old goal from the reset state, and waits until the tray is at
   rest (or, lockstep, the simulation stops moving): a reset in the middle of braking would let
   the controller brake towards the old target,
2. sets the recorder's ``metadata.*`` parameters (object, seed, start, goal, source 'sim',
   controller) through its parameter services,
3. calls ``/sim_bridge/reset`` and ``/recorder/start_episode``, enables the controller again,
4. publishes the episode's goal on ``/goal_pose`` (frame 'world', identity orientation,
   reliable + transient-local so that a late subscriber still gets it),
5. watches the simulator's ground truth: the tray (``/sim/tray_pose``) within ``goal_tolerance``
   of the goal and at rest (||[v; w]|| < ``rest_tolerance`` from consecutive poses) for
   ``settle_steps`` poses in a row: *reached*; the object's displacement (``/sim/slip``) above
   ``slip_limit`` (2 cm): *slip* (then, with ``mark_slip``, it calls ``/recorder/mark_slip`` so
   the bag carries the same label an operator would give); ``time_limit`` seconds of simulation
   time (the pose stamps) since the goal: *timeout*; the controller's ``/diagnostics`` status
   ``halted-*`` after it started moving: *halted* (a lockstep simulation would wait for ever),
   ``rejected-goal``: *rejected*; ``wall_time_limit`` of wall time without an outcome (a stalled
   simulation or no controller): *stalled*,
6. calls ``/recorder/stop_episode`` and logs one line (outcome, time, distance, slip, bag).

Goals are those of ``cvmpc eval``/``cvmpc collect`` with the same ``seed`` and ``start``
(uniform in the workspace box of ``config/workspace.yaml``, at least its ``min_distance`` from
the start). The node exits after the last episode (exit code 0; 1 when a required service is
missing or fails). The parameters are in :data:`HELP` and ``config/demonstrator.yaml``; a graph::

    sim_bridge   --ros-args -p object:=cube -p sync:=true
    controller   --ros-args -p controller:=mpc-friction -p object:=cube -p sync:=true
    recorder     --ros-args -p output_dir:=bags
    demonstrator --ros-args -p episodes:=10 -p seed:=0 -p object:=cube
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

HELP = """\
Collects demonstrations through the ROS graph (node name 'demonstrator'): the demonstrator is
a 'controller' node running controller:=mpc-friction plus this sequencing node, which per episode
resets the simulator, starts a recorder episode, publishes a random goal and waits for the
outcome (reached at rest, slip > slip_limit, time_limit, or the controller halted), then stops
the episode.

Calls (std_srvs/Trigger unless noted):
  /sim_bridge/reset                         reset robot and object
  /recorder/start_episode, /recorder/stop_episode, /recorder/mark_slip
  /recorder/set_parameters                  rcl_interfaces/SetParameters: the bag's metadata.*
  /controller/enable                        std_srvs/SetBool, if present: off across the reset
Publishes:
  /goal_pose         geometry_msgs/PoseStamped  frame 'world', reliable + transient local
Subscribes:
  /sim/tray_pose     geometry_msgs/PoseStamped  ground-truth tray pose (at goal, at rest)
  /sim/slip          std_msgs/Float64           ground-truth object displacement [m]
  /diagnostics       diagnostic_msgs/DiagnosticArray  the controller's status (halted, rejected)
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/demonstrator.yaml):
  episodes           number of episodes (default 1)
  seed               goal seed: the goals of 'cvmpc eval --seed' (default 0)
  start              start configuration 'center' or 'left' (default 'center'; as the bridge's)
  object             object name, for the bag metadata (default 'cube'; as the bridge's)
  controller         the controller node's controller, for the metadata (default 'mpc-friction')
  time_limit         [s] simulation time per episode (default 8.0)
  goal_tolerance     [m] tray-goal distance that counts as reached (default 0.02)
  rest_tolerance     [-] ||[v; w]|| (m/s, rad/s) that counts as at rest (default 0.02)
  settle_steps       consecutive poses at the goal and at rest (default 5)
  slip_limit         [m] object displacement that ends an episode (default 0.02)
  mark_slip          call /recorder/mark_slip when the slip limit is crossed (default true)
  wall_time_limit    [s] wall time per episode before giving up; <= 0: 10 x time_limit + 30
  service_timeout    [s] wait for the services at startup (default 30)
  reset_service, recorder, controller_enable   service names / recorder node name
"""

REACHED, SLIP, TIMEOUT, STALLED = "reached", "slip", "timeout", "stalled"
HALTED, REJECTED = "halted", "rejected"  #: the controller reported halted-* / rejected-goal


def tray_speed(dt: float, p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray) -> float:
    """||[v; w]|| between two poses ``dt`` seconds apart (quaternions w-x-y-z)."""
    v = float(np.linalg.norm(np.asarray(p1) - np.asarray(p0))) / dt
    w = 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q0))))) / dt
    return math.hypot(v, w)


@dataclass
class EpisodeMonitor:
    """Decides an episode's outcome from ground-truth tray poses and slip (no ROS).

    Feed :meth:`on_tray` (stamp [s], position, quaternion w-x-y-z), :meth:`on_slip` and
    :meth:`on_controller` (the controller's diagnostics status); ``outcome`` becomes REACHED,
    SLIP, TIMEOUT, HALTED (the controller halted after it started moving: a lockstep
    simulation then waits for ever) or REJECTED (it rejected the goal).
    """

    goal: np.ndarray
    goal_tolerance: float = 0.02
    rest_tolerance: float = 0.02
    slip_limit: float = 0.02
    time_limit: float = 8.0
    settle_steps: int = 5

    def __post_init__(self) -> None:
        self.goal = np.asarray(self.goal, dtype=np.float64)
        self.outcome = ""
        self.t0: float | None = None
        self.t_last = 0.0
        self.reached_at: float | None = None
        self.at_rest = 0
        self.dist = math.inf
        self.slip_max = 0.0
        self.n_poses = 0
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self._armed = False  # slip counts once a reading below the limit (the reset state) came
        self._moving = False  # the controller reported 'moving' for this goal
        self.reason = ""  #: the controller's reason for HALTED / REJECTED

    @property
    def elapsed(self) -> float:
        """[s] simulation time since the first pose."""
        return 0.0 if self.t0 is None else self.t_last - self.t0

    def on_slip(self, slip: float) -> None:
        if self.outcome:
            return
        if not self._armed:  # a late reading from before the reset must not end the new episode
            if float(slip) > self.slip_limit:
                return
            self._armed = True
        self.slip_max = max(self.slip_max, float(slip))
        if not self.outcome and self.slip_max > self.slip_limit:
            self.outcome = SLIP

    def on_controller(self, status: str, reason: str = "") -> None:
        if self.outcome:
            return
        if status == "moving":
            self._moving = True
        elif status.startswith("halted") and self._moving:
            self.outcome, self.reason = HALTED, f"{status}: {reason}" if reason else status
        elif status == "rejected-goal":
            self.outcome, self.reason = REJECTED, reason

    def on_tray(self, t: float, p: np.ndarray, quat: np.ndarray) -> None:
        if self.outcome:  # decided: keep the numbers of that moment
            return
        p = np.asarray(p, dtype=np.float64)
        quat = np.asarray(quat, dtype=np.float64)
        if self.t0 is None:
            self.t0 = t
        self.t_last = max(self.t_last, t)
        self.dist = float(np.linalg.norm(p - self.goal))
        prev, self._prev = self._prev, (t, p, quat)
        if prev is None:
            return
        dt = t - prev[0]
        if dt <= 1e-9:  # a republished state (lockstep idle) tells nothing about motion
            self._prev = prev
            return
        self.n_poses += 1
        if self.dist < self.goal_tolerance and tray_speed(dt, prev[1], prev[2], p, quat) < self.rest_tolerance:
            self.at_rest += 1
            if self.reached_at is None:
                self.reached_at = t
            if self.at_rest >= self.settle_steps:
                self.outcome = REACHED
                return
        else:
            self.at_rest = 0
            self.reached_at = None
        if self.elapsed >= self.time_limit:
            self.outcome = TIMEOUT

    @property
    def time_s(self) -> float:
        """[s] when the goal was reached (since the first pose), else the elapsed time."""
        if self.outcome == REACHED and self.reached_at is not None and self.t0 is not None:
            return self.reached_at - self.t0
        return self.elapsed


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="demonstrator", description=HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(remove_ros_args(["demonstrator", *argv])[1:])


class _Abort(Exception):
    """A required service is missing or failed."""


def _run_node(ros_argv: list[str]) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import ParameterDescriptor
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool, Trigger

    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes.conversions import pose_stamped_to_arrays, to_pose_stamped

    class Demonstrator(Node):
        def __init__(self) -> None:
            super().__init__("demonstrator")

            def p(name: str, default: Any, text: str) -> Any:
                return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value

            self.episodes = int(p("episodes", 1, "number of episodes"))
            self.seed = int(p("seed", 0, "goal seed"))
            self.start = str(p("start", "center", "start configuration"))
            self.object = str(p("object", "cube", "object (metadata)"))
            self.controller = str(p("controller", "mpc-friction", "the controller node's controller (metadata)"))
            self.time_limit = float(p("time_limit", 8.0, "[s] simulation time per episode"))
            self.goal_tolerance = float(p("goal_tolerance", 0.02, "[m] reached distance"))
            self.rest_tolerance = float(p("rest_tolerance", 0.02, "[-] at-rest ||[v; w]||"))
            self.settle_steps = int(p("settle_steps", 5, "poses at the goal and at rest"))
            self.slip_limit = float(p("slip_limit", 0.02, "[m] slip that ends an episode"))
            self.mark_slip = bool(p("mark_slip", True, "call /recorder/mark_slip on slip"))
            wall = float(p("wall_time_limit", 0.0, "[s] wall time per episode (<= 0: automatic)"))
            self.wall_limit = wall if wall > 0.0 else 10.0 * self.time_limit + 30.0
            self.service_timeout = float(p("service_timeout", 30.0, "[s] wait for the services"))
            reset = str(p("reset_service", "/sim_bridge/reset", "simulator reset service"))
            rec = str(p("recorder", "/recorder", "recorder node name")).rstrip("/")
            enable = str(p("controller_enable", "/controller/enable", "controller enable service ('' none)"))

            self.ex = SingleThreadedExecutor(context=self.context)
            self.ex.add_node(self)
            self.cli_reset = self.create_client(Trigger, reset)
            self.cli_start = self.create_client(Trigger, f"{rec}/start_episode")
            self.cli_stop = self.create_client(Trigger, f"{rec}/stop_episode")
            self.cli_mark = self.create_client(Trigger, f"{rec}/mark_slip")
            self.cli_params = self.create_client(SetParameters, f"{rec}/set_parameters")
            self.cli_enable = self.create_client(SetBool, enable) if enable else None
            goal_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.pub_goal = self.create_publisher(PoseStamped, "/goal_pose", goal_qos)
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(PoseStamped, "/sim/tray_pose", self.on_tray, qos)
            self.create_subscription(Float64, "/sim/slip", self.on_slip, qos)
            self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 10)
            self.monitor: EpisodeMonitor | None = None
            self.last_pose: tuple[float, np.ndarray, np.ndarray] | None = None
            self.last_pose_wall = -math.inf  # [s] monotonic arrival of the newest fresh pose
            self.last_speed = math.inf
            self.n_fresh = 0  # poses with a new stamp

        # ------------------------------------------------------------ plumbing
        def on_tray(self, msg: PoseStamped) -> None:
            try:
                pos, quat, _, t = pose_stamped_to_arrays(msg)
            except CvmpcError:
                return
            prev = self.last_pose
            if prev is None or t > prev[0] + 1e-9:
                self.last_pose, self.last_pose_wall = (t, pos, quat), time.monotonic()
                self.n_fresh += 1
                if prev is not None:
                    self.last_speed = tray_speed(t - prev[0], prev[1], prev[2], pos, quat)
            if self.monitor is not None:
                self.monitor.on_tray(t, pos, quat)

        def wait_at_rest(self, timeout: float = 10.0, quiet: float = 0.5) -> None:
            """Until the tray is at rest (two fresh poses) or no fresh pose came for ``quiet`` s
            (a lockstep simulation that nobody commands): so that the simulator is not reset while
            the controller is still braking (it would then brake towards the old target)."""
            n0 = self.n_fresh

            def settled() -> bool:
                if self.n_fresh >= n0 + 2 and self.last_speed < self.rest_tolerance:
                    return True
                return time.monotonic() - self.last_pose_wall > quiet

            if not self.spin_until(settled, timeout):
                self.get_logger().warning(f"the tray is not at rest after {timeout:g} s; resetting anyway")

        def on_slip(self, msg: Float64) -> None:
            if self.monitor is not None:
                self.monitor.on_slip(msg.data)

        def on_diagnostics(self, msg: DiagnosticArray) -> None:
            if self.monitor is None:
                return
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                if "status" in values and str(st.name).endswith("waiter controller"):
                    why = values.get("last_rejection" if values["status"] == "rejected-goal" else "reason", "")
                    self.monitor.on_controller(values["status"], why)

        def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
            t_end = time.monotonic() + timeout
            while not cond():
                if time.monotonic() >= t_end:
                    return False
                self.ex.spin_once(timeout_sec=0.02)
            return True

        def call(self, client: Any, request: Any, what: str, timeout: float = 30.0, attempt: float = 5.0) -> Any:
            """Call and wait; ask again after ``attempt`` s without a response (a server that has not
            discovered this client's response reader yet drops the response), up to ``timeout``."""
            t_end = time.monotonic() + timeout
            while True:
                fut = client.call_async(request)
                if self.spin_until(fut.done, min(attempt, t_end - time.monotonic())):
                    break
                client.remove_pending_request(fut)
                if time.monotonic() >= t_end:
                    raise _Abort(f"{what}: no response from {client.srv_name} within {timeout:g} s")
                self.get_logger().warning(f"{what}: no response from {client.srv_name} in {attempt:g} s, "
                                          "calling again")
            res = fut.result()
            if res is None:
                raise _Abort(f"{what}: {client.srv_name} failed: {fut.exception()}")
            return res

        def trigger(self, client: Any, what: str) -> str:
            res = self.call(client, Trigger.Request(), what)
            if not res.success:
                raise _Abort(f"{what} ({client.srv_name}): {res.message}")
            return str(res.message)

        def enable_controller(self, on: bool) -> None:
            if self.cli_enable is None:
                return
            res = self.call(self.cli_enable, SetBool.Request(data=on), "controller enable")
            if not res.success:
                self.get_logger().warning(f"{self.cli_enable.srv_name}({on}): {res.message}")

        def set_metadata(self, fields: dict[str, str]) -> None:
            req = SetParameters.Request(parameters=[
                Parameter(f"metadata.{k}", Parameter.Type.STRING, v).to_parameter_msg() for k, v in fields.items()])
            res = self.call(self.cli_params, req, "recorder metadata")
            bad = [r.reason for r in res.results if not r.successful]
            if bad:
                self.get_logger().warning(f"recorder metadata not set: {'; '.join(bad)}")

        def wait_for_services(self) -> None:
            required = [self.cli_reset, self.cli_start, self.cli_stop, self.cli_mark]
            if not self.spin_until(lambda: all(c.service_is_ready() for c in required), self.service_timeout):
                missing = [c.srv_name for c in required if not c.service_is_ready()]
                raise _Abort(f"services not available after {self.service_timeout:g} s: {', '.join(missing)} "
                             "(start sim_bridge and recorder first)")
            self.spin_until(lambda: False, 1.0)  # let the servers discover this node's response readers too
            if not self.cli_params.service_is_ready():
                self.get_logger().warning(f"{self.cli_params.srv_name} not available: bags get no metadata")
            if self.cli_enable is not None and not self.spin_until(self.cli_enable.service_is_ready, 2.0):
                self.get_logger().warning(
                    f"{self.cli_enable.srv_name} not available: is a controller node (controller:=mpc-friction) "
                    "running? Episodes will time out without one")
                self.cli_enable = None

        # ------------------------------------------------------------ episodes
        def run(self) -> int:
            from cvmpc_ros.evaluation.runner import EvalConfig, episode_goals

            goals = episode_goals(EvalConfig(controller=self.controller, object=self.object,
                                             episodes=self.episodes, seed=self.seed, start=self.start))
            self.wait_for_services()
            outcomes: dict[str, int] = {}
            for i, goal in enumerate(goals):
                out = self.episode(i, goal)
                outcomes[out] = outcomes.get(out, 0) + 1
            summary = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
            self.get_logger().info(f"{self.episodes} episodes done: {summary}")
            return 0

        def episode(self, i: int, goal: np.ndarray) -> str:
            self.monitor = None
            self.enable_controller(False)
            self.wait_at_rest()
            if self.cli_params.service_is_ready():
                self.set_metadata({"object": self.object, "seed": str(self.seed), "start": self.start,
                                   "goal": str([float(x) for x in goal]), "source": "sim",
                                   "controller": self.controller})
            self.trigger(self.cli_reset, "simulator reset")
            bag = self.trigger(self.cli_start, "start episode")
            self.spin_until(lambda: False, 0.05)  # let the reset's last state go by before watching
            self.enable_controller(True)
            mon = EpisodeMonitor(goal, self.goal_tolerance, self.rest_tolerance, self.slip_limit,
                                 self.time_limit, self.settle_steps)
            self.monitor = mon
            self.pub_goal.publish(to_pose_stamped(goal, [1.0, 0.0, 0.0, 0.0], "world", self.get_clock().now().to_msg()))
            if not self.spin_until(lambda: bool(mon.outcome), self.wall_limit):
                mon.outcome = STALLED
            self.monitor = None
            marked = ""
            if mon.outcome == SLIP and self.mark_slip:
                marked = ", slip marked" if self.call(self.cli_mark, Trigger.Request(), "mark slip").success else ""
            stopped = self.trigger(self.cli_stop, "stop episode")
            self.get_logger().info(
                f"episode {i + 1}/{self.episodes}: {mon.outcome} after {mon.time_s:.2f} s, goal "
                f"{np.round(goal, 3).tolist()}, distance {mon.dist * 1e3:.1f} mm, max slip "
                f"{mon.slip_max * 1e3:.1f} mm{marked}{f' ({mon.reason})' if mon.reason else ''} -> {stopped or bag}")
            return mon.outcome

    rclpy.init(args=ros_argv)
    node: Demonstrator | None = None
    try:
        node = Demonstrator()
        return node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        print("demonstrator: interrupted (the recorder closes the open bag)", file=sys.stderr)
        return 0  # Ctrl-C is how an operator ends a session: not a failure
    except (CvmpcError, _Abort) as exc:
        print(f"demonstrator: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros demonstrator``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(["demonstrator", *argv])


if __name__ == "__main__":
    sys.exit(main())
