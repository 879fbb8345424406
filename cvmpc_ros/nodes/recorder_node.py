"""``recorder``: the ROS 2 node that records one MCAP bag per episode.

It subscribes every topic of an episode bag (:data:`cvmpc_ros.bags.format.TOPICS`, or the
``topics`` parameter) with its message type, and writes what it receives — the serialized CDR
bytes as they came off the wire (``raw`` subscriptions, nothing is re-serialized) — into the
bag of the open episode. A message's log time is its receive time on the node clock (simulation
time with ``use_sim_time:=true``, else the system clock). Messages that arrive while no episode
is open are dropped (counted in the log).

Episodes are opened and closed through services (or ``auto_start`` opens the first at startup):

* ``~/start_episode`` (std_srvs/Trigger): opens a new bag and writes an ``episode_start`` event;
  the response message is the bag path. An episode still open is closed first.
* ``~/stop_episode`` (Trigger): writes an ``episode_stop`` event and closes the bag; the response
  message is the bag path and its message count.
* ``~/mark_slip`` (Trigger): the operator's slip label — an ``slip`` event stamped with the node
  clock's now(); the response message says the stamp. Fails when no episode is open.

Events are std_msgs/Header on ``/recorder/events`` (``stamp``: when, ``frame_id``: the kind, see
:mod:`cvmpc_ros.bags.format`): they are written straight into the bag and also published on that
topic so other tools see them. The recorder does not subscribe ``/recorder/events`` itself: the
bag's events are this recorder's.

Directory layout: one file per episode, nothing else::

    <output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap

with the local wall-clock time of the episode start and NNNN the episode counter of this
recorder run (0000, 0001, ...; skipped forward if such a file exists: bags are never
overwritten). A relative ``output_dir`` is relative to the recorder's working directory. Each
bag's ``cvmpc_episode`` metadata record holds the non-empty ``metadata.*`` parameters read when
the episode starts (``object``, ``seed``, ``start``, ``goal``, ``source``, ``controller``; a
sequencing node such as ``demonstrator`` sets them through the parameter services before each
episode), ``source`` defaulting to 'recorder'.

Crash safety: the bag is written by :class:`cvmpc_ros.bags.writer.BagWriter`, whose chunks are
closed and fsync'ed every ``flush_period`` of wall time; a steady-clock timer also flushes
whatever was written since its last tick, so a killed recorder (``kill -9``, power loss) loses
at most about ``flush_period`` seconds of messages even when the topics go quiet. A bag cut off
that way is read with ``read_bag(path, salvage=True)`` or rewritten into a complete new bag with
``cvmpc bag recover``.

QoS: keep-last depth 100, reliable by default (parameter ``reliability``): a reliable subscriber
gets every message of a reliable publisher (sim_bridge's, the controller's) but is not matched by
a best-effort-only one (sensor drivers, the sensor-data profile); ``best_effort`` matches both, at
the price of possible losses under load.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS
from cvmpc_ros.nodes.runtime import spin_node

#: The episode metadata fields the recorder takes from its ``metadata.<field>`` parameters.
METADATA_FIELDS = ("object", "seed", "start", "goal", "source", "controller")

HELP = f"""\
Records one ROS 2 MCAP bag per episode (node name 'recorder').

Bags: <output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap (NNNN: episode counter of this run).
Subscribes (raw CDR, QoS depth 100 of the 'reliability' parameter; log time = receive time on the node clock):
  every topic of the 'topics' parameter, by default all of an episode bag's:
{chr(10).join(f"    {t:<20} {m}" for t, m in TOPICS.items() if t != EVENT_TOPIC)}
Publishes:
  {EVENT_TOPIC:<20} std_msgs/Header  events (frame_id: {EVENT_START}, {EVENT_STOP}, {EVENT_SLIP}),
                                          also written into the bag
Services (std_srvs/Trigger):
  ~/start_episode      open a new bag (closing an open one); response message: the bag path
  ~/stop_episode       close the bag; response message: the bag path and message count
  ~/mark_slip          label a slip now (node clock) in the open episode; error if none is open
Parameters (--ros-args -p NAME:=VALUE, or --params-file config/recorder.yaml):
  output_dir           directory of the bags (default 'bags', relative to the working directory)
  topics               string array of topic names (types from the episode-bag format) or
                       'NAME:pkg/msg/Type' entries (default: all of the format's topics)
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

    parts = type_name.strip().split("/")
    if len(parts) == 2:
        pkg, kind, name = parts[0], "msg", parts[1]
    elif len(parts) == 3:
        pkg, kind, name = parts
    else:
        raise InputError(f"message type must be 'pkg/msg/Name', got '{type_name}'")
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"unknown message type '{type_name}' ({exc})") from exc


def normalize_type(type_name: str) -> str:
    """'pkg/Name' -> 'pkg/msg/Name' (bags store the three-part form)."""
    parts = type_name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else type_name.strip()


def parse_topics(entries: Sequence[str]) -> list[tuple[str, str]]:
    """(topic, type) of each ``topics`` entry: a name of the episode-bag format, or 'NAME:TYPE'.

    Raises:
        InputError: an unknown topic without a type, or a topic listed twice.
    """
    from cvmpc_ros.errors import InputError

    out: list[tuple[str, str]] = []
    for e in entries:
        e = str(e).strip()
        if not e:
            continue
        if ":" in e:
            topic, typ = (s.strip() for s in e.split(":", 1))
            typ = normalize_type(typ)
        elif e in TOPICS or "/" + e in TOPICS:
            topic = e
            typ = TOPICS.get(e) or TOPICS["/" + e]
        else:
            raise InputError(f"topic '{e}' is not an episode-bag topic ({', '.join(TOPICS)}); "
                             "give its type as 'NAME:pkg/msg/Type'")
        if any(t == topic for t, _ in out):
            raise InputError(f"topic '{topic}' is listed twice")
        out.append((topic, typ))
    return out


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


def bag_path(output_dir: Path, prefix: str, counter: int, wall_time: float | None = None) -> Path:
    """``<output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap`` (local time)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(time.time() if wall_time is None else wall_time))
    return output_dir / f"{prefix}_{stamp}_{counter:04d}.mcap"


def _text(value: Any) -> str:
    """A parameter value as a metadata string (arrays: comma-separated)."""
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return ",".join(str(v) for v in value)
    return str(value)


class _Sink:
    """A raw-subscription callback that knows its topic and type."""

    def __init__(self, write: Callable[[str, str, bytes], None], typ: str) -> None:
        self.write, self.typ, self.topic = write, typ, ""

    def __call__(self, data: bytes) -> None:
        self.write(self.topic, self.typ, data)


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="recorder", description=HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(remove_ros_args(["recorder", *argv])[1:])


def _run_node(ros_argv: list[str]) -> int:
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header
    from std_srvs.srv import Trigger

    from cvmpc_ros.bags.writer import BagWriter
    from cvmpc_ros.errors import CvmpcError

    event_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    event_type = TOPICS[EVENT_TOPIC]

    class Recorder(Node):
        def __init__(self) -> None:
            super().__init__("recorder")
            self.output_dir = Path(str(self.declare_parameter(
                "output_dir", "bags", ParameterDescriptor(description="directory of the bags")).value))
            entries = list(self.declare_parameter(
                "topics", [t for t in TOPICS if t != EVENT_TOPIC],
                ParameterDescriptor(description="topics to record ('NAME' or 'NAME:pkg/msg/Type')")).value)
            self.prefix = str(self.declare_parameter(
                "prefix", "episode", ParameterDescriptor(description="bag file name prefix")).value)
            d = ParameterDescriptor(description="[s] wall time between chunk flushes")
            d.floating_point_range = [FloatingPointRange(from_value=0.01, to_value=3600.0)]
            self.flush_period = float(self.declare_parameter("flush_period", 0.5, d).value)
            qos = recording_qos(str(self.declare_parameter(
                "reliability", "reliable",
                ParameterDescriptor(description="subscription reliability: reliable | best_effort")).value))
            auto_start = bool(self.declare_parameter(
                "auto_start", False, ParameterDescriptor(description="open an episode at startup")).value)
            for f in METADATA_FIELDS:
                self.declare_parameter(f"metadata.{f}", "", ParameterDescriptor(  # any type: seed:=7 is an int
                    description=f"episode metadata '{f}' (stored as a string)", dynamic_typing=True))

            self.writer: BagWriter | None = None
            self.counter = 0
            self.n_dropped = 0
            self._flushed_count = 0
            self.pub_events = self.create_publisher(Header, EVENT_TOPIC, event_qos)
            self.topics: list[tuple[str, str]] = []
            for topic, typ in parse_topics(entries):
                if topic in (EVENT_TOPIC, EVENT_TOPIC.lstrip("/")):
                    continue  # the recorder's own events go into the bag directly
                sink = _Sink(self.on_message, typ)
                sub = self.create_subscription(message_class(typ), topic, sink, qos, raw=True)
                sink.topic = sub.topic_name  # the resolved name (namespaces, remapping) names the channel
                self.topics.append((sink.topic, typ))
            self.create_service(Trigger, "~/start_episode", self.on_start)
            self.create_service(Trigger, "~/stop_episode", self.on_stop)
            self.create_service(Trigger, "~/mark_slip", self.on_mark_slip)
            self.create_timer(self.flush_period, self.on_flush_timer,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.get_logger().info(
                f"recording {len(self.topics)} topics into {self.output_dir.resolve()}/"
                f"{self.prefix}_*.mcap, flush every {self.flush_period:g} s")
            if auto_start:
                self.start_episode()

        # ------------------------------------------------------------ bag
        def on_message(self, topic: str, typ: str, data: bytes) -> None:
            if self.writer is None:
                self.n_dropped += 1
                return
            self.writer.write(topic, typ, bytes(data), self.get_clock().now().nanoseconds)

        def write_event(self, kind: str) -> tuple[int, str]:
            """Write and publish an event stamped now; returns (stamp ns, 'sec.nanosec')."""
            assert self.writer is not None
            now = self.get_clock().now()
            msg = Header(stamp=now.to_msg(), frame_id=kind)
            self.writer.write(EVENT_TOPIC, event_type, serialize_message(msg), now.nanoseconds)
            if self.context.ok():  # at Ctrl-C the bag is closed after the context is down
                self.pub_events.publish(msg)
            return now.nanoseconds, f"{msg.stamp.sec}.{msg.stamp.nanosec:09d}"

        def metadata(self) -> dict[str, str]:
            values = {f: self.get_parameter(f"metadata.{f}").value for f in METADATA_FIELDS}
            meta = {k: _text(v) for k, v in values.items() if v is not None and _text(v)}
            meta.setdefault("source", "recorder")
            return meta

        def start_episode(self) -> Path:
            if self.writer is not None:
                self.get_logger().warning(f"start_episode: closing the open episode {self.writer.path} first")
                self.stop_episode()
            path = bag_path(self.output_dir, self.prefix, self.counter)
            while path.exists():
                self.counter += 1
                path = bag_path(self.output_dir, self.prefix, self.counter)
            self.writer = BagWriter(path, flush_period=self.flush_period, episode=self.metadata())
            self._flushed_count = 0
            self.counter += 1
            self.write_event(EVENT_START)
            self.writer.flush()  # the header, metadata and start event are on disk at once
            self._flushed_count = self.writer.count
            self.get_logger().info(f"episode started: {path}")
            return path

        def stop_episode(self) -> tuple[Path, int]:
            assert self.writer is not None
            self.write_event(EVENT_STOP)
            w, self.writer = self.writer, None
            w.close()
            self.get_logger().info(f"episode stopped: {w.path} ({w.count} messages, "
                                   f"{self.n_dropped} dropped outside episodes so far)")
            return w.path, w.count

        # ------------------------------------------------------------ callbacks
        def on_flush_timer(self) -> None:
            w = self.writer
            if w is not None and w.count != self._flushed_count:
                w.flush()
                self._flushed_count = w.count

        def on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                path = self.start_episode()
            except (CvmpcError, OSError) as exc:
                self.writer = None
                response.success, response.message = False, f"cannot start an episode: {exc}"
                self.get_logger().error(response.message)
                return response
            response.success, response.message = True, str(path)
            return response

        def on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            if self.writer is None:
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
            if self.writer is None:
                response.success, response.message = False, "no episode is open: start_episode first"
                return response
            ns, text = self.write_event(EVENT_SLIP)
            response.success = True
            response.message = f"slip marked at {text} s ({ns} ns) in {self.writer.path}"
            self.get_logger().info(response.message)
            return response

        def shutdown(self) -> None:
            if self.writer is not None:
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
