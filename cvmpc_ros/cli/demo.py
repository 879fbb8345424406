"""``cvmpc demo``: the main job — the ROS nodes carrying the cube to a few goals, recorded.

Starts ``sim_bridge`` (lockstep), ``controller``, ``recorder`` and ``demonstrator`` as separate
processes talking over real DDS on a private, localhost-only ROS domain; the demonstrator
publishes the goals on ``/goal_pose`` one after the other and the recorder writes one MCAP bag
per goal. Then it reads the bags back and prints a line per goal and writes a PNG of the run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from cvmpc_ros.nodes.processes import interrupt, node_command


def register(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        help="the main job: ROS nodes (sim_bridge, controller, recorder) carry the object to goals",
        description=(
            "Run sim_bridge (MuJoCo, lockstep), the controller node (default: CV-MPC with the shipped "
            "model), the recorder and the demonstrator's goal sequencing as separate ROS 2 processes "
            "over real DDS (a private ROS_DOMAIN_ID, localhost only); publish --goals random goals on "
            "/goal_pose, record each to an MCAP bag in --out/bags, print a table per goal (reached, "
            "slip, time, max tilt, max speed) and write --out/demo.png. Headless; nothing to configure."
        ),
    )
    p.add_argument("--controller", default="cvmpc", help="controller config for the controller node")
    p.add_argument("--object", default="cube")
    p.add_argument("--goals", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--time-limit", type=float, default=8.0, help="[s] simulated time per goal")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="directory for bags, logs and the PNG")
    p.set_defaults(func=run)


def summarize_bag(path: Path) -> dict[str, Any]:
    """Per-goal figures from a recorded episode (ground truth from /sim/*, tray motion from /tray/*)."""
    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.rotations import quat_wxyz_to_rotation

    c = read_bag(path, salvage=True)
    goal_s = c.metadata.get("cvmpc_episode", {}).get("goal", "")
    try:
        goal = np.array(json.loads(goal_s), dtype=float).reshape(3)
    except (ValueError, TypeError):
        goal = np.full(3, np.nan)
    poses = [m.decode() for m in c.topic("/sim/tray_pose")]
    t = np.array([(m.log_time_ns - c.messages[0].log_time_ns) * 1e-9 for m in c.topic("/sim/tray_pose")])
    p = np.array([[x.pose.position.x, x.pose.position.y, x.pose.position.z] for x in poses])
    tilt = np.array([np.degrees(np.arccos(np.clip(quat_wxyz_to_rotation(
        x.pose.orientation.w, x.pose.orientation.x, x.pose.orientation.y, x.pose.orientation.z)[2, 2], -1, 1)))
        for x in poses])
    tw = [m.decode().twist for m in c.topic("/tray/twist")]
    speed = np.array([np.linalg.norm([x.linear.x, x.linear.y, x.linear.z]) for x in tw])
    slip = np.array([m.decode().data for m in c.topic("/sim/slip")])
    dist = np.linalg.norm(p - goal, axis=1) if len(p) else np.array([np.inf])
    reached_idx = np.nonzero(dist < 0.02)[0]
    slipped = bool(slip.size and slip.max() > 0.02)
    reached = bool(reached_idx.size) and not slipped
    return {"bag": path.name, "goal": goal, "reached": reached,
            "slip_mm": float(slip.max() * 1e3) if slip.size else 0.0,
            "time_s": float(t[reached_idx[0]]) if reached else float("nan"),
            "tilt_max_deg": float(tilt.max()) if tilt.size else 0.0, "v_max": float(speed.max()) if speed.size else 0.0,
            "t": t, "tilt": tilt, "dist": dist, "slip": slip, "speed": speed}


def plot_demo(rows: list[dict[str, Any]], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, r in enumerate(rows):
        lab = f"goal {i}: {'reached' if r['reached'] else 'failed'}"
        n = min(len(r["t"]), len(r["dist"]))
        axes[0].plot(r["t"][:n], r["dist"][:n], label=lab)
        axes[1].plot(r["t"][: len(r["tilt"])], r["tilt"])
        m = min(len(r["t"]), len(r["speed"]))
        axes[2].plot(r["t"][:m], r["speed"][:m])
        k = min(len(r["t"]), len(r["slip"]))
        axes[3].plot(r["t"][:k], 1e3 * r["slip"][:k])
    for ax, yl in zip(axes, ("goal distance [m]", "tilt [deg]", "||v|| [m/s]", "slip [mm]"), strict=True):
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.02, color="g", ls="--", lw=0.8)
    axes[3].axhline(20, color="r", ls="--", lw=0.8)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time since the goal [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def run(args: argparse.Namespace) -> int:
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.errors import CvmpcError, InputError

    if args.goals < 1:
        raise InputError("--goals must be >= 1")
    make_controller(args.controller, args.object)  # fail fast on a bad name, object or model
    out: Path = args.out
    bags = out / "bags"
    if bags.exists() and any(bags.glob("*.mcap")):
        stamp = time.strftime("%Y%m%d-%H%M%S")
        bags = out / f"bags_{stamp}"
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 100), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    common = ["-p", f"object:={args.object}", "-p", "use_sim_time:=true"]
    specs = {
        "sim_bridge": [*node_command("sim_bridge"), "--ros-args", "-p", "sync:=true", "-p", f"object:={args.object}"],
        "controller": [*node_command("controller"), "--ros-args", "-p", f"controller:={args.controller}",
                       "-p", "sync:=true", *common],
        "recorder": [*node_command("recorder"), "--ros-args", "-p", f"output_dir:={bags}", "-p", "use_sim_time:=true"],
    }
    print(f"cvmpc demo: sim_bridge + controller ({args.controller}) + recorder + demonstrator on ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']} (localhost); {args.goals} goals, object {args.object}; logs in {out}")
    procs: dict[str, subprocess.Popen[bytes]] = {}
    try:
        for name, cmd in specs.items():
            procs[name] = subprocess.Popen(cmd, env=env, stdout=open(out / f"{name}.log", "wb"),
                                           stderr=subprocess.STDOUT)
        demo = [*node_command("demonstrator"), "--ros-args", "-p", f"episodes:={args.goals}",
                "-p", f"seed:={args.seed}", "-p", f"controller:={args.controller}",
                "-p", f"time_limit:={args.time_limit}", *common]
        t0 = time.perf_counter()
        with open(out / "demonstrator.log", "wb") as log:
            rc = subprocess.run(demo, env=env, stdout=log, stderr=subprocess.STDOUT,
                                timeout=120 + 60 * args.goals * args.time_limit / 8.0).returncode
        wall = time.perf_counter() - t0
    except subprocess.TimeoutExpired as exc:
        raise CvmpcError(f"the demonstrator did not finish in time; see the logs in {out}") from exc
    finally:
        interrupt(procs.values())
    if rc != 0:
        raise CvmpcError(f"the demonstrator exited with {rc}; see {out / 'demonstrator.log'}")
    files = sorted(bags.glob("*.mcap"))
    rows = [summarize_bag(f) for f in files if f.stat().st_size > 0]
    rows = [r for r in rows if len(r["t"])]
    print(f"{'goal [m]':<22} {'result':<8} {'slip[mm]':>8} {'time[s]':>7} {'tilt[deg]':>9} {'|v|max':>7}  bag")
    for r in rows:
        print(f"{np.round(r['goal'], 3).tolist()!s:<22} {'reached' if r['reached'] else 'FAILED':<8} "
              f"{r['slip_mm']:8.1f} {r['time_s']:7.2f} {r['tilt_max_deg']:9.1f} {r['v_max']:7.2f}  {r['bag']}")
    n_ok = sum(r["reached"] for r in rows)
    png = plot_demo(rows, out / "demo.png", f"{args.controller} carrying {args.object} (ROS nodes, lockstep)")
    print(f"{n_ok}/{len(rows)} goals reached without slip in {wall:.0f} s wall time; bags in {bags}; wrote {png}")
    return 0
