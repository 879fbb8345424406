"""``cvmpc bag``: inspect episode bags and recover crashed ones."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("bag", help="inspect or recover ROS 2 MCAP episode bags",
                       description="Inspect (info) or recover (rewrite a truncated bag into a complete new one) "
                                   "episode bags. The original bag is never modified.")
    bsub = p.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    info = bsub.add_parser("info", help="topics, types, message counts, duration, episode metadata")
    info.add_argument("bags", nargs="+", type=Path)
    info.add_argument("--salvage", action="store_true", help="read what is readable of a truncated bag")
    info.set_defaults(func=run_info)
    rec = bsub.add_parser("recover", help="rewrite the readable part of a crashed bag into a complete one")
    rec.add_argument("bag", type=Path)
    rec.add_argument("-o", "--output", type=Path, required=True, help="the new bag (must not exist)")
    rec.set_defaults(func=run_recover)


def run_info(args: argparse.Namespace) -> int:
    from cvmpc_ros.bags.reader import read_bag

    for path in args.bags:
        c = read_bag(path, salvage=args.salvage)
        t = [m.log_time_ns for m in c.messages]
        dur = (max(t) - min(t)) * 1e-9 if t else 0.0
        state = "complete" if c.complete else f"TRUNCATED ({c.error})"
        print(f"{path}: {len(c.messages)} messages, {dur:.2f} s, {state}")
        for k, v in c.metadata.items():
            print(f"  metadata {k}: {v}")
        counts = c.counts()
        for topic, msgtype in sorted(c.channels.items()):
            print(f"  {topic:<20} {msgtype:<36} {counts.get(topic, 0):>7}")
    return 0


def run_recover(args: argparse.Namespace) -> int:
    from cvmpc_ros.bags.reader import recover_bag

    c = recover_bag(args.bag, args.output)
    lost = "" if c.complete else f" (the original was truncated: {c.error})"
    print(f"wrote {args.output}: {len(c.messages)} messages recovered from {args.bag}{lost}")
    return 0
