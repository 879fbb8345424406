"""``cvmpc label``: episode bags -> labelled tray-state transitions (x, c, x', done)."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "label",
        help="turn episode bags into a dataset of labelled tray-state transitions",
        description=(
            "Read episode bags (files, or directories of *.mcap) and write the transitions "
            "(x, c, x', done) of the tray state at the control rate: x = [p, R, v, w, a, alpha] "
            "(world frame), from which every observation set (full, vel_acc_rot, vel_acc, rot) "
            "derives. Labels: --source sim takes the ground-truth slip (/sim/slip): c = c_friction "
            "on the transition where slip crosses 2 cm, and the episode ends there; --source "
            "operator takes the first ~/mark_slip event instead (the operator's button, recorded "
            "on /recorder/events), moved back by --reaction-delay (the operator's reaction time: "
            "the press comes that long after the slip). Everything else is c = 0, and an "
            "episode's last transition is terminal. Bags are only read, never modified."
        ),
    )
    p.add_argument("bags", nargs="+", type=Path, help="bag files or directories of bags")
    p.add_argument("-o", "--output", type=Path, required=True, help="dataset file to write (.npz)")
    p.add_argument("--source", choices=("sim", "operator"), default="sim",
                   help="sim: the ground-truth slip (/sim/slip); operator: the ~/mark_slip events (default sim)")
    p.add_argument("--reaction-delay", type=float, default=0.0, metavar="S",
                   help="[s] --source operator: each mark is moved back by S, the operator's reaction time "
                        "(default 0)")
    p.add_argument("--c-friction", type=float, default=1.0, help="cost of a slip transition")
    p.add_argument("--salvage", action="store_true",
                   help="keep the complete messages of truncated bags instead of stopping with an error")
    p.add_argument("--force", action="store_true", help="overwrite an existing dataset file")
    p.set_defaults(func=run)


def bag_files(paths: list[Path]) -> list[Path]:
    from cvmpc_ros.errors import InputError

    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise InputError(f"{p}: no .mcap bags in this directory")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise InputError(f"{p}: no such bag file or directory")
    return out


def run(args: argparse.Namespace) -> int:
    from cvmpc_ros.bags.episodes import episode_states, slip_index
    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.learning.dataset import concatenate, transitions_from_episode

    out = args.output if args.output.suffix == ".npz" else args.output.with_suffix(args.output.suffix + ".npz")
    if out.exists() and not args.force:
        raise InputError(f"{out} exists; use --force to overwrite it")
    delay = float(args.reaction_delay)
    if not (math.isfinite(delay) and delay >= 0.0):
        raise InputError(f"--reaction-delay must be a finite number of seconds >= 0, got {args.reaction_delay}")
    if delay and args.source != "operator":
        raise InputError("--reaction-delay applies to --source operator only (the simulator's slip is not late)")
    files = bag_files(args.bags)
    episodes, names, salvaged = [], [], []
    dt = None
    for f in files:
        contents = read_bag(f, salvage=args.salvage)
        if not contents.complete:
            salvaged.append(f.name)
        ep = episode_states(contents, args.source)
        if ep.slip_t_ns is not None and delay:
            ep = dataclasses.replace(ep, slip_t_ns=ep.slip_t_ns - round(delay * 1e9))
        if len(ep.t_ns) >= 2:
            d = float(abs(ep.t_ns[1] - ep.t_ns[0])) * 1e-9
            dt = d if dt is None else dt
        tr = transitions_from_episode(ep.states, slip_index(ep), c_friction=args.c_friction)
        episodes.append(tr)
        names.append(f.name)
    ds = concatenate(episodes, source=", ".join(str(b) for b in args.bags), c_friction=args.c_friction,
                     control_dt=dt or 0.02,
                     extra_metadata={"bags": names, "label_source": args.source, "salvaged": salvaged,
                                     "reaction_delay": delay})
    path = ds.save(out)
    how = f"{args.source} labels" + (f", marks moved back {delay:g} s" if delay else "")
    print(f"labelled {len(episodes)} episodes ({how}): {len(ds)} transitions, "
          f"{ds.n_slips} slips -> {path}" + (f"; salvaged {len(salvaged)} truncated bags" if salvaged else ""))
    return 0
