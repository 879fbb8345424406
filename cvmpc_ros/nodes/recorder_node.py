"""``recorder``: the ROS 2 node that records one MCAP bag per episode.

It subscribes every topic of an episode bag (:data:`cvmpc_ros.bags.format.TOPICS`, or the
``topics`` parameter) with its message type, and writes what it receives — the serialized CDR
bytes as they came off the wire (``raw`` subscriptions, nothing is re-serialized) — into the
bag of the open episode. A message's log time is its receive time on the node clock (simulation
time with ``use_sim_time:=true``, else the system clock). Messages that arrive while no episode
is open are dropped (counted in the log).

Episodes are opened and closed through ``~/start_episode`` / ``~/stop_episode`` (std_srvs/Trigger;
or ``auto_start`` opens the first at startup); ``~/mark_slip`` is the operator's slip label, a
``slip`` event stamped with the node clock's now(). Events are std_msgs/Header on
``/recorder/events`` (``stamp``: when, ``frame_id``: the kind, :mod:`cvmpc_ros.bags.format`),
written straight into the bag and also published (the recorder does not subscribe them itself).

Bag names, metadata and crash safety (chunks fsync'ed every ``flush_period``; ``cvmpc bag
recover``) are those of :mod:`cvmpc_ros.bags.recording`, which holds the logic of this node;
this module declares the parameters, subscribes and serves. ``source:=operator`` (demonstrations
on the real robot) leaves the simulator's ``/sim/*`` out of the recorded topics.

QoS: keep-last depth 100, reliable by default (parameter ``reliability``): a reliable subscriber
gets every message of a reliable publisher (sim_bridge's, the controller's) but is not matched by
a best-effort-only one (sensor drivers, the sensor-data profile); ``best_effort`` matches both, at
the price of possible losses under load.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cvmpc_ros.bags import recording as R
from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS
from cvmpc_ros.nodes.runtime import spin_node

HELP = f"""\
Records one ROS 2 MCAP bag per episode (node name 'recorder').

Bags: <output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap (NNNN: episode counter of this run).
Subscribes (raw CDR, QoS depth 100 of the 'reliability' parameter; log time = receive time on the node clock):
  every topic of the 'topics' parameter, by default all of an episode bag's:
{chr(10).join(f"    {t:<20} {m}" for t, m in TOPICS.items() if t != EVENT_TOPIC)}
  with source:=operator (a real robot) the /sim/* topics are left out whatever 'topics' says
Publishes:
  {EVENT_TOPIC:<20} std_msgs/Header  events (frame_id: {EVENT_START}, {EVENT_STOP}, {EVENT_SLIP}),
                                          also written into the bag
Services (std_srvs/Trigger):
  ~/start_episode      open a new bag (closing an open one); response message: the bag path
  ~/stop_episode       close the bag; response message: the bag path and message count
  ~/mark_slip          label a slip now (node clock) in the open episode; error if none is open
                       (the operator's label: 'cvmpc label --source operator' reads these events)
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/recorder.yaml):
  output_dir           directory of the bags (default 'bags', relative to the working directory)
  topics               string array of topic names (types from the episode-bag format) or
                       'NAME:pkg/msg/Type' entries (default: all of the format's topics)
  source               'sim' (default) or 'operator': demonstrations on the real robot, no /sim/*
  prefix               file name prefix (default 'episode')
  flush_period         [s] wall time between chunk flushes: the most a crash loses (default 0.5)
  reliability          'reliable' (default: every message of reliable publishers) or 'best_effort'
                       (also matches best-effort publishers such as sensor drivers)
  auto_start           open the first episode at startup (default false)
  metadata.object, metadata.seed, metadata.start, metadata.goal, metadata.source, metadata.controller
                       strings for the bag's cvmpc_episode metadata, read at each episode start
"""


def message_class(type_name: str) -> Any:
    """The rclpy message class of a type name 'pkg/msg/Name' (or 'pkg/Name').

    Raises:
        InputError: a malformed name or a type whose Python package is not installed.
    """
    from cvmpc_ros.errors import InputError

    pkg, kind, name = R.split_type(type_name)
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"unknown message type '{type_name}' ({exc})") from exc


RELIABILITY = ("reliable", "best_effort")


def recording_qos(reliability: str) -> Any:
    """The recorder's subscription QoS: keep-last depth 100, ``reliability`` of :data:`RELIABILITY`.

    Raises:
        ConfigError: another reliability name.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from cvmpc_ros.errors import ConfigError

    if reliability not in RELIABILITY:
        raise ConfigError(f"reliability must be one of {', '.join(RELIABILITY)}, got '{reliability}'",
                          field="reliability")
    policy = ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(depth=100, reliability=policy)


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="recorder", description=HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(remove_ros_args(["recorder", *argv])[1:])


def _run_node(ros_argv: list[str]) -> int:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header
    from std_srvs.srv import Trigger

    from cvmpc_ros.errors import CvmpcError

    event_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    class Recorder(Node):
        def __init__(self) -> None:
            super().__init__("recorder")

            def p(name: str, default: Any, text: str, **kw: Any) -> Any:
                return self.declare_parameter(name, default, ParameterDescriptor(description=text, **kw)).value

            cfg = R.RecorderConfig(
                output_dir=Path(str(p("output_dir", "bags", "directory of the bags"))),
                prefix=str(p("prefix", "episode", "bag file name prefix")),
                flush_period=float(p("flush_period", 0.5, "[s] wall time between chunk flushes (0.01..3600)")))
            entries = list(p("topics", R.default_topics(), "topics to record ('NAME' or 'NAME:pkg/msg/Type')"))
            source = str(p("source", "sim", "sim | operator (operator: /sim/* are not recorded)"))
            qos = recording_qos(str(p("reliability", "reliable", "subscription reliability: reliable | best_effort")))
            auto_start = bool(p("auto_start", False, "open an episode at startup"))
            for f in R.METADATA_FIELDS:  # any type: seed:=7 is an int
                p(f"metadata.{f}", "", f"episode metadata '{f}' (stored as a string)", dynamic_typing=True)

            self.rec = R.EpisodeRecorder(cfg, lambda: int(self.get_clock().now().nanoseconds))
            self.pub_events = self.create_publisher(Header, EVENT_TOPIC, event_qos)
            wanted, dropped = R.recorded_topics(entries, source)
            if dropped:
                self.get_logger().info(f"source operator: not recording {', '.join(dropped)} (simulator only)")
            self.topics: list[tuple[str, str]] = []
            for topic, typ in wanted:
                sink = R.RawSink(self.rec.write, typ)
                sub = self.create_subscription(message_class(typ), topic, sink, qos, raw=True)
                sink.topic = sub.topic_name  # the resolved name (namespaces, remapping) names the channel
                self.topics.append((sink.topic, typ))
            self.create_service(Trigger, "~/start_episode", self.on_start)
            self.create_service(Trigger, "~/stop_episode", self.on_stop)
            self.create_service(Trigger, "~/mark_slip", self.on_mark_slip)
            self.create_timer(cfg.flush_period, self.rec.tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.get_logger().info(
                f"recording {len(self.topics)} topics into {cfg.output_dir.resolve()}/"
                f"{cfg.prefix}_*.mcap, flush every {cfg.flush_period:g} s")
            if auto_start:
                self.start_episode()

        def publish_event(self, ns: int, kind: str) -> None:
            if self.context.ok():  # at Ctrl-C the bag is closed after the context is down
                msg = Header(frame_id=kind)
                msg.stamp.sec, msg.stamp.nanosec = divmod(ns, 1_000_000_000)
                self.pub_events.publish(msg)

        def start_episode(self) -> Path:
            if self.rec.writer is not None:
                self.get_logger().warning(f"start_episode: closing the open episode {self.rec.writer.path} first")
                self.stop_episode()
            meta = R.episode_metadata({f: self.get_parameter(f"metadata.{f}").value for f in R.METADATA_FIELDS})
            path = self.rec.start(meta)
            self.publish_event(self.rec.last_event_ns, EVENT_START)
            self.get_logger().info(f"episode started: {path}")
            return path

        def stop_episode(self) -> tuple[Path, int]:
            path, count = self.rec.stop()
            self.publish_event(self.rec.last_event_ns, EVENT_STOP)
            self.get_logger().info(f"episode stopped: {path} ({count} messages, "
                                   f"{self.rec.n_dropped} dropped outside episodes so far)")
            return path, count

        def on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                path = self.start_episode()
            except (CvmpcError, OSError) as exc:
                self.rec.writer = None
                response.success, response.message = False, f"cannot start an episode: {exc}"
                self.get_logger().error(response.message)
                return response
            response.success, response.message = True, str(path)
            return response

        def on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if not self.rec.open:
                response.success, response.message = False, "no episode is open"
                return response
            try:
                path, count = self.stop_episode()
            except (CvmpcError, OSError) as exc:
                response.success, response.message = False, f"closing the bag failed: {exc}"
                self.get_logger().error(response.message)
                return response
            response.success, response.message = True, f"{path} ({count} messages)"
            return response

        def on_mark_slip(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if self.rec.writer is None:
                response.success, response.message = False, "no episode is open: start_episode first"
                return response
            ns = self.rec.mark_slip()
            self.publish_event(ns, EVENT_SLIP)
            response.success = True
            response.message = f"slip marked at {R.stamp_text(ns)} s ({ns} ns) in {self.rec.writer.path}"
            self.get_logger().info(response.message)
            return response

        def shutdown(self) -> None:
            if self.rec.open:
                self.stop_episode()

    return spin_node("recorder", Recorder, ros_argv, on_exit=lambda n: n.shutdown())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros recorder``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    _parse_args(argv)  # --help exits here, before rclpy.init
    return _run_node(["recorder", *argv])


if __name__ == "__main__":
    sys.exit(main())
