"""``cvmpc demo``: the main job — the ROS nodes carrying the cube to a few goals, recorded.

Starts ``sim_bridge`` (lockstep), ``controller``, ``recorder`` and ``demonstrator`` as separate
processes talking over real DDS on a private, localhost-only ROS domain; the demonstrator
publishes the goals on ``/goal_pose`` one after the other and the recorder writes one MCAP bag
per goal. Then it reads the bags back and prints a line per goal and writes a PNG of the run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from cvmpc_ros.cli.robot_option import add_robot_argument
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
    add_robot_argument(p)
    p.set_defaults(func=run)


#: [ns] a clock jump at least this large in a bag's joint states is the simulator's reset (at a reset
#: that follows motion the bridge moves its clock to the next multiple of 100 s, at least
#: ``sim_bridge.bridge.RESET_GAP``, 0.1 s, ahead)
RESET_JUMP_NS = 50_000_000


def episode_origin(stamps_ns: np.ndarray, q: np.ndarray, q_start: np.ndarray, period_ns: int) -> int:
    """[ns] The robot-clock stamp of an episode's reset, from the joint states of its bag.

    ``stamps_ns`` (n,) ascending integer stamps, ``q`` (n, nq) the measured positions, ``q_start``
    the start configuration (the reset state's q, bit-exact), ``period_ns`` the control period.
    In lockstep the simulation stands still after the reset until the controller answers it with
    the goal's first message, so the state one period after the reset is the first that moved:
    the origin is one period before the first state after both the last state at ``q_start`` (the
    reset state, when the bag has it) and the reset's clock jump (states of before the reset that
    reached the recorder after the bag opened are older than it). Nothing moved: the last stamp.
    Integers, so that the origin is the same whether the bag has the reset state or not."""
    n = len(stamps_ns)
    if n == 0:
        return 0
    home = np.nonzero(np.all(q == q_start[None, :], axis=1))[0]
    jumps = np.nonzero(np.diff(stamps_ns) >= RESET_JUMP_NS)[0]
    first = max(int(home[-1]) + 1 if home.size else 0, int(jumps[0]) + 1 if jumps.size else 0)
    if first >= n:
        return int(stamps_ns[-1])
    return int(stamps_ns[first]) - int(period_ns)


#: what the controller node logs once it is constructed (model loaded, warmed up, topics created)
CONTROLLER_READY = " believing '"


def wait_for_log(path: Path, text: str, proc: subprocess.Popen[bytes], timeout: float) -> bool:
    """Until ``text`` appears in the log file ``path`` of ``proc`` (True), ``proc`` exits or
    ``timeout`` [s] passes (False; the caller goes on, as it did before waiting)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and proc.poll() is None:
        if path.is_file() and text in path.read_text(errors="replace"):
            return True
        time.sleep(0.1)
    return False


def summarize_bag(path: Path, time_limit: float = 8.0, robot: str = "panda") -> dict[str, Any]:
    """Per-goal figures from a recorded episode, from the simulator's ground truth alone
    (/joint_states, /sim/tray_pose, /sim/object_pose) on the robot clock of their stamps.

    The goal is judged as the demonstrator judges it, by the episode judge
    (:meth:`cvmpc_ros.evaluation.metrics.Settling.judge`) fed one period per tray pose (reached: the
    tray within 2 cm of the goal and at rest, ||[v; w]|| < 0.02 between consecutive poses, for 5
    poses — or until the bag ends:
    the demonstrator stops the bag at the streak's last pose and the recorder may take the stop
    before it has written the last poses; slip: the object more than 2 cm from where the reset put
    it on the tray; timeout: ``time_limit`` [s]), timed from the episode's reset
    (:func:`episode_origin`). The figures cover the reset up to the first pose of the at-rest
    streak (reached; ``time_s`` is its time, as in ``cvmpc eval``), the slip or the time limit:
    the largest slip, tilt and speed between consecutive poses. So they depend on the simulated
    motion only — not on the recorder's log times (when it received what), on which messages of
    the controller it had matched yet, nor on where the bag ended.
    """
    from cvmpc_ros.bags.reader import read_bag
    from cvmpc_ros.demos.monitor import tray_speed
    from cvmpc_ros.evaluation.metrics import REACHED, SLIP, Settling
    from cvmpc_ros.robot.config import load_robot_config
    from cvmpc_ros.rotations import quat_wxyz_to_rotation
    from sim_bridge.simulator import Simulator, load_simulator_config

    def stamp(msg: Any) -> int:
        return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)

    def xyz(v: Any) -> np.ndarray:
        return np.array([v.x, v.y, v.z], dtype=np.float64)

    c = read_bag(path, salvage=True)
    meta = c.metadata.get("cvmpc_episode", {})
    try:
        goal = np.array(json.loads(meta.get("goal", "")), dtype=float).reshape(3)
    except (ValueError, TypeError):
        goal = np.full(3, np.nan)
    start = meta.get("start", "center")
    panda = load_robot_config(robot)  # the bag's joint names and start configurations
    period_ns = round(load_simulator_config().control_period * 1e9)
    names = list(panda.joint_names)
    js: dict[int, np.ndarray] = {}
    for m in c.topic("/joint_states"):
        x = m.decode()
        if set(names) <= set(x.name):
            js.setdefault(stamp(x), np.asarray(x.position, dtype=np.float64)[[list(x.name).index(n) for n in names]])
    js_t = np.array(sorted(js), dtype=np.int64)
    origin = episode_origin(js_t, np.array([js[t] for t in js_t]).reshape(len(js_t), len(names)),
                            panda.home_q(start), period_ns)
    # the slip as the bridge computes it: the object's displacement in the tray frame since the reset
    p_obj0 = Simulator(meta.get("object", "cube"), robot=panda).reset(start=start).object_pos
    slip_at = {stamp(x): float(np.linalg.norm(xyz(x.pose.position) - p_obj0))
               for x in (m.decode() for m in c.topic("/sim/object_pose"))}
    poses: dict[int, Any] = {}
    for m in c.topic("/sim/tray_pose"):
        x = m.decode()
        if stamp(x) >= origin:
            poses.setdefault(stamp(x), x.pose)
    ns = np.array(sorted(poses), dtype=np.int64)
    t = (ns - origin) * 1e-9  #: [s] since the reset
    p = np.array([xyz(poses[k].position) for k in ns]).reshape(len(ns), 3)
    quat = np.array([[poses[k].orientation.w, poses[k].orientation.x, poses[k].orientation.y,
                      poses[k].orientation.z] for k in ns]).reshape(len(ns), 4)
    dist = np.linalg.norm(p - goal, axis=1)
    slip = np.array([slip_at.get(int(k), math.nan) for k in ns])
    settling, outcome, end, i_streak = Settling(), "", len(ns), 0
    for i in range(len(ns)):
        # the first pose has no speed (nan: never at rest, the streak stays empty)
        speed_i = math.nan if i == 0 else tray_speed(t[i] - t[i - 1], p[i - 1], quat[i - 1], p[i], quat[i])
        verdict = settling.judge(float(dist[i]), speed_i, float(t[i]), float(slip[i]))
        if verdict == SLIP:
            outcome, end = SLIP, i + 1
            break
        i_streak = i if settling.at_rest == 1 else i_streak
        if verdict == REACHED:
            outcome = REACHED
            break
        if t[i] >= time_limit:
            outcome, end = "timeout", i + 1
            break
    if not outcome and settling.reached_at is not None:
        # the bag ended in the at-rest streak: the demonstrator stopped it at the streak's last pose,
        # and the recorder may take the stop before writing the last poses
        outcome = "reached"
    if outcome == REACHED:
        end = i_streak + 1  # the figures end where the streak starts (the bag always has it)
    t, p, dist, slip = t[:end], p[:end], dist[:end], slip[:end]
    tilt = np.array([np.degrees(np.arccos(np.clip(quat_wxyz_to_rotation(*w)[2, 2], -1, 1))) for w in quat[:end]])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t) if len(t) > 1 else np.zeros(0)
    finite = slip[np.isfinite(slip)]
    reached = outcome == "reached"
    return {"bag": path.name, "goal": goal, "reached": reached, "outcome": outcome or "unfinished",
            "origin_s": origin * 1e-9, "slip_mm": float(finite.max() * 1e3) if finite.size else 0.0,
            "time_s": float(t[end - 1]) if reached else math.nan,
            "tilt_max_deg": float(tilt.max()) if tilt.size else 0.0, "v_max": float(speed.max()) if speed.size else 0.0,
            "t": t, "tilt": tilt, "dist": dist if len(dist) else np.array([np.inf]), "slip": slip, "speed": speed}


def plot_demo(rows: list[dict[str, Any]], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, SLIP_LIMIT

    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, r in enumerate(rows):
        lab = f"goal {i}: {'reached' if r['reached'] else 'failed'}"
        n = min(len(r["t"]), len(r["dist"]))
        axes[0].plot(r["t"][:n], r["dist"][:n], label=lab)
        axes[1].plot(r["t"][: len(r["tilt"])], r["tilt"])
        m = min(len(r["t"]) - 1, len(r["speed"]))
        axes[2].plot(r["t"][1:m + 1], r["speed"][:m])
        k = min(len(r["t"]), len(r["slip"]))
        axes[3].plot(r["t"][:k], 1e3 * r["slip"][:k])
    for ax, yl in zip(axes, ("goal distance [m]", "tilt [deg]", "||v|| [m/s]", "slip [mm]"), strict=True):
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    axes[0].axhline(GOAL_TOLERANCE, color="g", ls="--", lw=0.8)
    axes[3].axhline(SLIP_LIMIT * 1e3, color="r", ls="--", lw=0.8)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time since the reset [s] (robot clock)")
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
    make_controller(args.controller, args.object, robot=args.robot)  # fail fast on a bad name, object, model
    out: Path = args.out
    bags = out / "bags"
    if bags.exists() and any(bags.glob("*.mcap")):
        stamp = time.strftime("%Y%m%d-%H%M%S")
        bags = out / f"bags_{stamp}"
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(100 + os.getpid() % 100), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    # every node reads the same robot profile (a node that does not declare `robot` ignores it)
    robot = ["-p", f"robot:={args.robot}"]
    common = ["-p", f"object:={args.object}", "-p", "use_sim_time:=true", *robot]
    specs = {
        "sim_bridge": [*node_command("sim_bridge"), "--ros-args", "-p", "sync:=true", "-p", f"object:={args.object}",
                       *robot],
        "controller": [*node_command("controller"), "--ros-args", "-p", f"controller:={args.controller}",
                       "-p", "sync:=true", *common],
        "recorder": [*node_command("recorder"), "--ros-args", "-p", f"output_dir:={bags}", "-p", "use_sim_time:=true",
                     *robot],
    }
    print(f"cvmpc demo: sim_bridge + controller ({args.controller}) + recorder + demonstrator on ROS_DOMAIN_ID "
          f"{env['ROS_DOMAIN_ID']} (localhost); {args.goals} goals, object {args.object}; logs in {out}")
    procs: dict[str, subprocess.Popen[bytes]] = {}
    try:
        for name, cmd in specs.items():
            procs[name] = subprocess.Popen(cmd, env=env, stdout=open(out / f"{name}.log", "wb"),
                                           stderr=subprocess.STDOUT)
        # The demonstrator starts once the controller is up (it loads the model and warms up, seconds):
        # so that the controller is there with a joint state when the demonstrator first disables it
        # (otherwise the first goal runs on another robot-clock offset, see the README) and the
        # recorder has matched its topics before the first bag opens.
        wait_for_log(out / "controller.log", CONTROLLER_READY, procs["controller"], timeout=120.0)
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
    rows = [summarize_bag(f, args.time_limit, args.robot) for f in files if f.stat().st_size > 0]
    rows = [r for r in rows if len(r["t"])]
    print(f"{'goal [m]':<22} {'result':<8} {'slip[mm]':>8} {'time[s]':>7} {'tilt[deg]':>9} {'|v|max':>7}  bag")
    for r in rows:
        print(f"{np.round(r['goal'], 3).tolist()!s:<22} {'reached' if r['reached'] else r['outcome'].upper():<8} "
              f"{r['slip_mm']:8.1f} {r['time_s']:7.2f} {r['tilt_max_deg']:9.1f} {r['v_max']:7.2f}  {r['bag']}")
    n_ok = sum(r["reached"] for r in rows)
    png = plot_demo(rows, out / "demo.png", f"{args.controller} carrying {args.object} (ROS nodes, lockstep)")
    print(f"{n_ok}/{len(rows)} goals reached without slip in {wall:.0f} s wall time; bags in {bags}; wrote {png}")
    return 0
