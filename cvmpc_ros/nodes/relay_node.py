"""``command_relay``: the network between the controller and the robot, emulated.

Between the ``controller`` node and the robot's joint_trajectory_controller there is a network and
the robot PC's middleware: messages arrive late, jittered, now and then not at all. This node stands
for that hop: it takes every ``trajectory_msgs/JointTrajectory`` on ``joint_command_in`` and sends it
on ``joint_command`` after a random delay, uniform in [0, ``max_delay``] (seeded by ``seed``: message
n always gets the n-th draw), dropping every ``drop_every``-th message. Run the controller with
``joint_command:=joint_command_in`` and the robot (``sim_bridge``) as usual.

Each message leaves at its own due time (its receipt by the middleware plus its delay) from a
dedicated sender thread that sleeps until the earliest due time, not from a timer tick; messages are
forwarded as received (serialized bytes, never decoded). A message is never held back for an
earlier one: with delays that differ by more than the spacing of the messages, they may leave in
another order than they came — as on a real network (with the controller's 20 ms period and delays
under 20 ms this cannot happen). ``/diagnostics`` (1 Hz) counts what was received, forwarded,
dropped and reordered, and how late after its due time each message actually left.
"""

from __future__ import annotations

import argparse
import heapq
import random
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

from cvmpc_ros.nodes.runtime import spin_node

HELP = """\
The network / robot PC hop between the controller and the robot, emulated (node name
'command_relay'): every message is forwarded after a random delay, some are dropped.

Subscribes:
  joint_command_in   trajectory_msgs/JointTrajectory  the controller's commands (run it with
                                                       joint_command:=joint_command_in)
Publishes:
  joint_command      trajectory_msgs/JointTrajectory  the same messages, each after its own delay
                                                       uniform in [0, max_delay] from its receipt;
                                                       every drop_every-th one not at all. A message
                                                       leaves at its due time even if an earlier one
                                                       is still waiting (reordering is allowed, as on
                                                       a network)
  /diagnostics       diagnostic_msgs/DiagnosticArray  received, forwarded, dropped, reordered, pending;
                                                       send lateness after the due time (p95, max) [ms];
                                                       1 Hz
Both topics reliable, keep-last depth 10 (as the controller and sim_bridge).
Parameters (--ros-args -p NAME:=VALUE):
  max_delay          [s] largest delay, >= 0 (default 0.008)
  drop_every         drop every n-th message (the 5th, 10th, ... for 5); 0 = drop none (default 5)
  seed               seed of the delays (default 0)
"""


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog="command_relay", description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return parser.parse_args(remove_ros_args(["command_relay", *argv])[1:])


class RelaySchedule:
    """Which messages go, and when (ROS-free): the seeded delay of each and the drops.

    Args:
        max_delay: [s] the delays are uniform in [0, max_delay].
        drop_every: every n-th message (1-based) is dropped; 0: none.
        seed: of the delays (message n always gets the n-th draw, dropped or not).
    """

    def __init__(self, max_delay: float, drop_every: int, seed: int):
        from cvmpc_ros.errors import ConfigError

        if not 0.0 <= max_delay < float("inf"):
            raise ConfigError(f"must be a finite number >= 0, got {max_delay}", field="max_delay")
        if drop_every < 0:
            raise ConfigError(f"must be >= 0 (0: drop none), got {drop_every}", field="drop_every")
        self.max_delay = float(max_delay)
        self.drop_every = int(drop_every)
        self._rng = random.Random(seed)
        self.n = 0  #: messages seen

    def next(self) -> float | None:
        """The delay [s] of the next message, or None: it is dropped."""
        self.n += 1
        delay = self._rng.uniform(0.0, self.max_delay)
        if self.drop_every and self.n % self.drop_every == 0:
            return None
        return delay


def _run_node(ros_argv: list[str]) -> int:
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.errors import ConfigError
    from cvmpc_ros.nodes.conversions import sec_to_time, to_diagnostic_array

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class CommandRelay(Node):
        def __init__(self) -> None:
            super().__init__("command_relay")
            def p(name: str, default: Any, text: str) -> Any:
                # dynamic typing: max_delay:=0 (an integer on the command line) is fine too; checked below
                desc = ParameterDescriptor(description=text, dynamic_typing=True)
                return self.declare_parameter(name, default, desc).value

            max_delay = p("max_delay", 0.008, "[s] largest random delay (uniform in [0, max_delay])")
            drop_every = p("drop_every", 5, "drop every n-th message; 0: none")
            seed = p("seed", 0, "seed of the delays")
            for name, v, kinds in (("max_delay", max_delay, (int, float)), ("drop_every", drop_every, (int,)),
                                   ("seed", seed, (int,))):
                if isinstance(v, bool) or not isinstance(v, kinds):
                    raise ConfigError(f"must be {'a number' if float in kinds else 'an integer'}, got {v!r}",
                                      field=name)
            self.schedule = RelaySchedule(float(max_delay), drop_every, seed)

            self.cv = threading.Condition()
            self.queue: list[tuple[float, int, bytes]] = []  #: heap of (due monotonic time [s], seq, message)
            self.running = True
            self.received = self.forwarded = self.dropped = self.reordered = 0
            self.last_sent_seq = -1
            self.late_ms: deque[float] = deque(maxlen=500)  #: how late after its due time each message left

            self.pub = self.create_publisher(JointTrajectory, "joint_command", qos)
            self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
            # (a callback of two arguments gets the message info; rclpy's annotation knows only one)
            self.create_subscription(JointTrajectory, "joint_command_in", self.on_message,  # type: ignore[arg-type]
                                     qos, raw=True)
            self.steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(1.0, self.publish_diagnostics, clock=self.steady)
            self.sender = threading.Thread(target=self.send_loop, name="command_relay_sender", daemon=True)
            self.sender.start()
            self.get_logger().info(
                f"command_relay: joint_command_in -> joint_command, delay uniform in [0, {max_delay * 1e3:g}] ms "
                f"(seed {seed}), " + (f"dropping every {drop_every}th message" if drop_every else "dropping none"))

        def on_message(self, data: bytes, info: Any) -> None:  # two arguments: rclpy passes the message info
            now = time.monotonic()
            # the middleware's receipt time (system clock, taken by the DDS receive thread) rather than
            # this callback's: the relay's own executor latency is not part of the emulated delay
            rx = int(info.get("received_timestamp", 0))
            t_rx = min(now, max(now - 0.05, now - (time.time() - rx * 1e-9))) if rx > 0 else now
            with self.cv:
                seq = self.received
                self.received += 1
                delay = self.schedule.next()
                if delay is None:
                    self.dropped += 1
                    return
                heapq.heappush(self.queue, (t_rx + delay, seq, bytes(data)))
                self.cv.notify()

        def send_loop(self) -> None:
            """The sender thread: sleep until the earliest due time, send, repeat."""
            while True:
                with self.cv:
                    while self.running and (not self.queue or self.queue[0][0] > time.monotonic()):
                        self.cv.wait(None if not self.queue else self.queue[0][0] - time.monotonic())
                    if not self.running:
                        return
                    due, seq, data = heapq.heappop(self.queue)
                try:
                    self.pub.publish(data)
                except Exception as exc:  # the context went away under the publisher (Ctrl-C)
                    if not self.running or not self.context.ok():
                        return
                    self.get_logger().error(f"forwarding failed: {exc!r}", throttle_duration_sec=1.0)
                    continue
                late = (time.monotonic() - due) * 1e3
                with self.cv:
                    self.forwarded += 1
                    self.late_ms.append(late)
                    if seq < self.last_sent_seq:
                        self.reordered += 1
                    self.last_sent_seq = max(self.last_sent_seq, seq)

        def stop(self) -> None:
            with self.cv:
                self.running = False
                self.cv.notify_all()
            self.sender.join(timeout=1.0)

        def publish_diagnostics(self) -> None:
            with self.cv:
                late = sorted(self.late_ms)
                values: dict[str, object] = {
                    "received": self.received, "forwarded": self.forwarded, "dropped": self.dropped,
                    "reordered": self.reordered, "pending": len(self.queue),
                    "max_delay_ms": self.schedule.max_delay * 1e3, "drop_every": self.schedule.drop_every,
                    "send_late_ms_p95": late[min(len(late) - 1, int(0.95 * len(late)))] if late else 0.0,
                    "send_late_ms_max": late[-1] if late else 0.0,
                }
            self.pub_diag.publish(to_diagnostic_array(
                f"{self.get_name()}: network", "ok", "relaying", values,
                stamp=sec_to_time(time.time()), hardware_id="network"))

    def stop(node: CommandRelay) -> None:
        node.stop()

    return spin_node("command_relay", CommandRelay, ros_argv, on_exit=stop)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros command_relay`` / ``python -m cvmpc_ros.nodes.relay_node``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.

    Returns:
        0, or 2 for a bad parameter (one line on stderr).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(["command_relay", *argv])


if __name__ == "__main__":
    sys.exit(main())
