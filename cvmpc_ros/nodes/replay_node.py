"""``replay``: play an episode bag back onto the ROS graph with its original timing.

``replay BAG [--rate R] [--topics T ...] [--loop]`` publishes every message of the bag (or of the
chosen topics) on its topic with its type — the stored CDR bytes as they are (raw publishing, no
re-serialization) — in log-time order. Message k goes out when the wall clock has advanced
``(log_time_k - log_time_0) / rate`` since the start of playback (an absolute schedule: sleeps do
not accumulate drift). Stamps inside the messages are left as recorded; ``--clock`` also
publishes ``/clock`` (rosgraph_msgs/Clock) with each message's log time so that nodes running
with ``use_sim_time:=true`` follow the bag's clock. The node exits when the bag has been played
(``--loop``: again and again until Ctrl-C).

DDS discovery takes a moment: ``--wait-subscribers S`` waits up to S seconds before playing
until every publisher has a subscriber (no wait by default), and at the end the node waits up to
``--linger`` seconds (0.5) for reliable messages to be acknowledged before it exits.

QoS: reliable, keep-last depth 100 (matches reliable and best-effort subscribers).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

DESCRIPTION = """\
Play an episode bag (ROS 2 MCAP) back onto the ROS graph with its original timing
(node name 'replay'). Each message is published raw (its stored CDR) on its topic with its type,
(log_time - first log_time) / rate after the start on the wall clock. Exits when done.
ROS arguments (--ros-args -r ... ) go after the options."""


def _parse_args(argv: Sequence[str]) -> argparse.Namespace:
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="replay", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", type=Path, help="the .mcap episode bag")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    parser.add_argument("--topics", nargs="+", metavar="T", default=None,
                        help="play only these topics (default: all of the bag's)")
    parser.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    parser.add_argument("--clock", action="store_true",
                        help="also publish /clock with each message's log time (for use_sim_time)")
    parser.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                        help="wait up to S seconds until every publisher has a subscriber (default 0)")
    parser.add_argument("--linger", type=float, default=0.5, metavar="S",
                        help="at the end, wait up to S seconds for subscribers to acknowledge (default 0.5)")
    parser.add_argument("--salvage", action="store_true",
                        help="play the readable part of a truncated (crashed) bag")
    args = parser.parse_args(remove_ros_args(["replay", *argv])[1:])
    if not args.rate > 0.0:
        parser.error(f"--rate must be > 0, got {args.rate}")
    if args.wait_subscribers < 0.0 or args.linger < 0.0:
        parser.error("--wait-subscribers and --linger must be >= 0")
    return args


def _run(args: argparse.Namespace, ros_argv: list[str]) -> int:
    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.errors import CvmpcError
    from cvmpc_ros.nodes.recorder_node import message_class

    try:
        contents = read_bag(args.bag, topics=args.topics, salvage=args.salvage)
    except CvmpcError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    if args.topics is not None:
        missing = [t for t in args.topics if t not in contents.channels]
        if missing:
            print(f"replay: error: {args.bag}: no topic {', '.join(missing)} (the bag has "
                  f"{', '.join(sorted(contents.channels))})", file=sys.stderr)
            return 2
    messages = sorted(contents.messages, key=lambda m: m.log_time_ns)  # stable: file order for ties
    if not messages:
        print(f"replay: {args.bag}: no messages to play", file=sys.stderr)
        return 0

    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock as ClockMsg

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    rclpy.init(args=ros_argv)
    node = None
    try:
        node = rclpy.create_node("replay")
        log = node.get_logger()
        pubs = {}
        for topic in sorted({m.topic for m in messages}):
            typ = contents.channels[topic]
            try:
                pubs[topic] = node.create_publisher(message_class(typ), topic, qos)
            except CvmpcError as exc:
                log.warning(f"skipping {topic}: {exc}")
        messages = [m for m in messages if m.topic in pubs]
        clock_pub = node.create_publisher(ClockMsg, "/clock", qos) if args.clock else None

        if args.wait_subscribers > 0.0:
            t_end = time.monotonic() + args.wait_subscribers
            while time.monotonic() < t_end and any(p.get_subscription_count() == 0 for p in pubs.values()):
                time.sleep(0.02)
            lonely = [t for t, p in pubs.items() if p.get_subscription_count() == 0]
            if lonely:
                log.warning(f"no subscriber after {args.wait_subscribers:g} s on {', '.join(lonely)}")

        t0 = messages[0].log_time_ns
        span = (messages[-1].log_time_ns - t0) * 1e-9
        log.info(f"playing {len(messages)} messages on {len(pubs)} topics from {args.bag} "
                 f"({span:.2f} s at rate {args.rate:g}{', looping' if args.loop else ''})")
        n_loops = 0
        while True:
            start = time.monotonic()
            for m in messages:
                delay = start + (m.log_time_ns - t0) * 1e-9 / args.rate - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
                if clock_pub is not None:
                    stamp = ClockMsg()
                    stamp.clock.sec, stamp.clock.nanosec = divmod(m.log_time_ns, 1_000_000_000)
                    clock_pub.publish(stamp)
                pubs[m.topic].publish(m.cdr)
            n_loops += 1
            if not args.loop:
                break
        t_ack = time.monotonic() + args.linger  # give reliable retransmissions a moment
        for p in pubs.values():
            p.wait_for_all_acked(Duration(nanoseconds=max(0, round((t_ack - time.monotonic()) * 1e9))))
        log.info(f"played {len(messages)} messages{f' x {n_loops}' if n_loops > 1 else ''}")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # rclpy's SIGINT handler shuts the context down; a publish in flight then fails with
        # "publisher's context is invalid". That is the interrupt, not an error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``ros2 run cvmpc_ros replay BAG ...``).

    Args:
        argv: command-line arguments without the program name (default ``sys.argv[1:]``),
            ROS arguments (``--ros-args ...``) included.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)  # --help and usage errors exit here, before rclpy.init
    return _run(args, ["replay", *argv])


if __name__ == "__main__":
    sys.exit(main())
