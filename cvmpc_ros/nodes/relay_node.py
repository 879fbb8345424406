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
dropped and reordered, and how late after its due time each message actually left. The schedule,
the queue and the counters are :mod:`cvmpc_ros.evaluation.network`'s (ROS-free); this file wires
them to the topics and the sender thread.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from cvmpc_ros.evaluation.network import RelaySchedule  # re-exported: its old home
from cvmpc_ros.nodes.runtime import spin_node

__all__ = ["HELP", "RelaySchedule", "main"]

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


def _run_node(ros_argv: list[str]) -> int:
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.errors import ConfigError
    from cvmpc_ros.evaluation.network import RelayQueue, receipt_time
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
            self.queue = RelayQueue(RelaySchedule(float(max_delay), drop_every, seed))
            self.cv = threading.Condition()  #: guards the queue; the sender thread waits on it
            self.running = True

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
            # the middleware's receipt time (system clock, taken by the DDS receive thread) rather than
            # this callback's: the relay's own executor latency is not part of the emulated delay
            t_rx = receipt_time(time.monotonic(), int(info.get("received_timestamp", 0)), time.time())
            with self.cv:
                if self.queue.push(data, t_rx):
                    self.cv.notify()

        def send_loop(self) -> None:
            """The sender thread: sleep until the earliest due time, send, repeat."""
            while True:
                with self.cv:
                    while self.running and ((due := self.queue.next_due()) is None or due > time.monotonic()):
                        self.cv.wait(None if due is None else due - time.monotonic())
                    if not self.running:
                        return
                    due, seq, data = self.queue.pop()
                try:
                    self.pub.publish(data)
                except Exception as exc:  # the context went away under the publisher (Ctrl-C)
                    if not self.running or not self.context.ok():
                        return
                    self.get_logger().error(f"forwarding failed: {exc!r}", throttle_duration_sec=1.0)
                    continue
                now = time.monotonic()
                with self.cv:
                    self.queue.sent(due, seq, now)

        def stop(self) -> None:
            with self.cv:
                self.running = False
                self.cv.notify_all()
            self.sender.join(timeout=1.0)

        def publish_diagnostics(self) -> None:
            with self.cv:
                values = self.queue.diagnostic_values()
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
