"""``cvmpc value-plot``: a model's values along recorded episodes, next to their slip."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser(
        "value-plot",
        help="plot a value ensemble along episode bags next to the object's slip",
        description=(
            "For each episode bag: the tray states through the model's observation set, the "
            "ensemble's mean value and member spread over time, and the ground-truth slip "
            "(/sim/slip) or the operator's slip marks. Use held-out bags (not in the training set) "
            "to see whether the values rise before slips."
        ),
    )
    p.add_argument("bags", nargs="+", type=Path, help="bag files or directories")
    p.add_argument("--model", required=True, type=Path, help="model directory")
    p.add_argument("--out", type=Path, default=Path("out/values.png"))
    p.add_argument("--max-episodes", type=int, default=6)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch

    from cvmpc_ros.bags.episodes import episode_states
    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.cli.label import bag_files
    from cvmpc_ros.learning.model_io import load_model

    loaded = load_model(args.model)
    files = bag_files(args.bags)[: args.max_episodes]
    fig, axes = plt.subplots(len(files), 1, figsize=(8, 2.2 * len(files)), sharex=True, squeeze=False)
    summary = []
    for ax, f in zip(axes[:, 0], files, strict=True):
        c = read_bag(f, salvage=True)
        ep = episode_states(c, "sim" if "/sim/slip" in c.channels else "operator")
        t = (ep.t_ns - ep.t_ns[0]) * 1e-9
        V = loaded.model.evaluate_states(torch.as_tensor(ep.states, dtype=torch.float32)).numpy()  # (K, T)
        m, s = V.mean(0), V.std(0)
        ax.plot(t, m, color="C0", label="V mean")
        ax.fill_between(t, m - s, m + s, color="C0", alpha=0.25, label="± member std")
        ax.set_ylabel("V")
        ax2 = ax.twinx()
        slip = c.topic("/sim/slip")
        if slip:
            ts = np.array([(x.log_time_ns - ep.t_ns[0]) * 1e-9 for x in slip])
            ax2.plot(ts, [1e3 * x.decode().data for x in slip], color="C3", label="slip")
            ax2.axhline(20.0, color="C3", ls="--", lw=0.8)
        if ep.slip_t_ns is not None:
            ax.axvline((ep.slip_t_ns - ep.t_ns[0]) * 1e-9, color="k", lw=0.8)
        ax2.set_ylabel("slip [mm]", color="C3")
        ax.set_title(f"{f.name}: {'SLIP' if ep.slip_t_ns is not None else 'no slip'}", fontsize=9)
        summary.append((f.name, ep.slip_t_ns is not None, float(m.max()), float(m.mean())))
    axes[0, 0].legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{args.model.name}: {loaded.kind}, obs {loaded.obs_set}, K {loaded.model.K}")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    for name, slipped, vmax, vmean in summary:
        print(f"{name:<24} {'slip' if slipped else 'ok  '}  V max {vmax:.3f}  mean {vmean:.3f}")
    print(f"wrote {args.out}")
    return 0
