"""The real-time bench (``cvmpc bench-realtime``): the 50 Hz loop over DDS against its lockstep reference.

Starts ``sim_bridge`` (real time) and ``controller`` as subprocesses on a private ROS domain
(localhost discovery) — with ``--relay`` also ``command_relay`` between them (the controller's
``joint_command`` remapped to ``joint_command_in``: the network's delays and losses) — and sends a
sequence of goals (:func:`cvmpc_ros.evaluation.sequence.sequence_goals`), each when the previous one
is over: reached (the controller's status 'reached' *and* the measured tray at rest within the goal
tolerance for ``settle_steps`` periods, the judgement of the lockstep evaluation), halted, or timed
out. Per goal it reports reached or not, the time, and the object's largest slip on the tray during
the goal (from ``/sim/object_pose``, measured from its pose at the goal's start), beside the same
figures of :func:`~cvmpc_ros.evaluation.sequence.run_goal_sequence` on the same goals (run in this
process after the nodes stopped). The slips should agree; the times only roughly: the controller's
approach to a goal is sensitive to the period the goal starts in (in lockstep, starting the next goal
one period later moved its time from 4.3 s to the 10 s limit), and a real-time goal starts within a
period or so of the lockstep one. It also times every command arriving in this process (the
median / p95 / max period; target p95 <= 22 ms), and reports the controller's step times, the
bridge's JTC counters and the CPU time each process used.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from cvmpc_ros.errors import CvmpcError, InputError
from cvmpc_ros.evaluation.metrics import Settling
from cvmpc_ros.nodes.processes import interrupt, node_command

PERIOD_LIMIT_MS = 22.0  #: [ms] a command period above this is late (the issue's target for p95)
HALTED = ("halted-stale-state", "halted-limit")


def _cpu_seconds(pid: int) -> float:
    """utime + stime of a live process [s] (Linux /proc), NaN if unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _machine_busy_seconds() -> float:
    """CPU seconds all cores have been busy since boot (Linux /proc/stat), NaN if unavailable."""
    try:
        v = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
        idle = v[3] + (v[4] if len(v) > 4 else 0)
        return (sum(v[:8]) - idle) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _self_cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


def period_stats(arrivals: np.ndarray, limit_ms: float = PERIOD_LIMIT_MS) -> dict[str, float]:
    """Statistics of the periods [ms] between consecutive arrival times [s]."""
    per = np.diff(np.asarray(arrivals, dtype=np.float64)) * 1e3
    if per.size == 0:
        raise InputError("fewer than two joint_command messages arrived: nothing to measure")
    return {
        "n_periods": int(per.size),
        "median_ms": float(np.median(per)),
        "p95_ms": float(np.percentile(per, 95)),
        "p99_ms": float(np.percentile(per, 99)),
        "max_ms": float(per.max()),
        "mean_rate_hz": float(1e3 / per.mean()),
        "share_over_limit": float(np.mean(per > limit_ms)),
        "limit_ms": limit_ms,
    }


def diag_goal_is(values: dict[str, str], goal: Sequence[float] | np.ndarray, tol: float = 1e-4) -> bool:
    """Whether the controller's diagnostics ``values`` are about ``goal`` (its 'goal' entry, written
    with 6 significant digits)."""
    try:
        g = [float(x) for x in values.get("goal", "").split(",") if x.strip()]
    except ValueError:
        return False
    return len(g) == 3 and bool(np.all(np.abs(np.asarray(g) - np.asarray(goal, dtype=np.float64)) < tol))


@dataclass(eq=False)
class GoalWatch:
    """One goal of a real-time run judged from the measured joint states and the object's ground-truth
    pose, as :func:`~cvmpc_ros.evaluation.sequence.run_goal_sequence` judges the lockstep one (ROS-free:
    feed it the messages' contents).

    At the first joint state of every control period (stamps on the robot clock, periods counted from
    ``clock_start``) the tray's position and speed (Pinocchio, ``panda.tray_state``) count towards
    the ``settle_steps`` periods at rest within the goal tolerance; the slip is the largest distance of
    the object (in the tray frame) from where it was at the goal's start."""

    goal: np.ndarray  #: (3,) [m]
    panda: Any  #: the robot model (``tray_state``)
    t_start: float  #: [s] robot time the goal was sent (the newest joint state's stamp then)
    p_start: np.ndarray  #: (3,) [m] the object's position on the tray then
    period: float = 0.02
    clock_start: float = 1.0  #: [s] robot time of the simulator's reset (its periods start there)
    settle_steps: int = 5
    slip_max: float = 0.0  #: [m]
    settled: bool = False
    _k: int = -1
    dist: float = math.nan  #: [m] the tray's distance from the goal at the last period
    settling: Settling = field(init=False)  #: the at-rest streak (robot-clock times)

    def __post_init__(self) -> None:
        self.settling = Settling(self.settle_steps)

    @property
    def reached_at(self) -> float | None:
        """[s] robot time of the first period of the at-rest streak."""
        return self.settling.reached_at

    def on_joint_state(self, stamp: float, q: np.ndarray, dq: np.ndarray) -> None:
        k = math.floor((stamp - self.clock_start) / self.period + 1e-6)
        if k == self._k or stamp <= self.t_start or self.settled:
            return
        self._k = k
        st = self.panda.tray_state(np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64), np.zeros(len(q)))
        self.dist = float(np.linalg.norm(st["p"] - self.goal))
        speed = math.hypot(float(np.linalg.norm(st["v"])), float(np.linalg.norm(st["w"])))
        self.settled = self.settling.update(self.dist, speed, stamp)

    def on_object_pose(self, stamp: float, p: np.ndarray) -> None:
        if stamp > self.t_start:
            self.slip_max = max(self.slip_max, float(np.linalg.norm(np.asarray(p) - self.p_start)))


@dataclass
class _Goal:
    goal: list[float]
    watch: GoalWatch
    t_wall: float  #: perf_counter when sent
    slip0: float  #: /sim/slip when sent [m]
    slip_scalar_max: float = 0.0  #: max /sim/slip during the goal [m]
    status_reached_s: float | None = None  #: [s] wall time from sending to the controller's 'reached'
    outcome: str = ""  #: 'reached', 'timeout' or a halted status
    duration_s: float = 0.0  #: [s] wall time until the next goal was sent
    statuses: list[str] = field(default_factory=list)


def _lockstep(args: argparse.Namespace, goals: list[np.ndarray], tracking: str, start: str) -> list[Any]:
    """run_goal_sequence of the goals, with the controller node's noise seed."""
    import torch

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.evaluation.sequence import run_goal_sequence
    from cvmpc_ros.objects import load_object
    from sim_bridge.simulator import Simulator

    torch.set_num_threads(args.torch_threads)
    obj = load_object(args.object)
    ctl = make_controller(args.controller, obj)
    sim = Simulator(obj, tracking=tracking)
    return run_goal_sequence(ctl, sim, obj, goals, start=start, seed=ctl.mppi.config.seed,
                             time_limit_per_goal=args.goal_timeout, settle_steps=args.settle_steps)


def run(args: argparse.Namespace) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.evaluation.sequence import sequence_goals
    from cvmpc_ros.nodes.conversions import diagnostic_values, joint_state_to_arrays, pose_stamped_to_arrays
    from cvmpc_ros.nodes.conversions import to_pose_stamped as pose_msg
    from cvmpc_ros.paths import config_dir
    from cvmpc_ros.robot.model import build_panda_model
    from cvmpc_ros.yamlio import load_yaml
    from sim_bridge.simulator import CLOCK_START

    if args.goals < 1 or args.goal_timeout <= 0 or args.settle_steps < 1:
        raise InputError("--goals and --settle-steps must be >= 1, --goal-timeout > 0")
    if args.relay and (args.relay_delay < 0 or args.relay_drop < 0):
        raise InputError("--relay-delay and --relay-drop must be >= 0")
    dom = args.domain if args.domain is not None else 150 + os.getpid() % 50
    if not 0 <= dom <= 232:
        raise InputError(f"--domain must be in 0..232, got {dom}")
    cfg = config_dir()
    bridge_params = load_yaml(cfg / "sim_bridge.yaml").get("sim_bridge", {}).get("ros__parameters", {})
    tracking, start = str(bridge_params.get("tracking", "computed_torque")), str(bridge_params.get("start", "center"))
    goals = sequence_goals(args.goals, args.seed, start)
    panda = build_panda_model()
    names = list(panda.config.joint_names)
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    log_dir = Path(os.environ.get("TMPDIR", "/tmp"))
    node_names = ["sim_bridge", "controller", *(["command_relay"] if args.relay else [])]
    logs = {name: (log_dir / f"cvmpc_bench_realtime_{os.getpid()}_{name}.log") for name in node_names}
    files = {name: open(path, "wb") for name, path in logs.items()}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    old_range = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    load_before = os.getloadavg()
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = args.pin == "auto" and len(cpus) >= 2
    ctl_cpus, rest_cpus = ({cpus[-1]}, set(cpus[:-1])) if pin else (set(cpus), set(cpus))
    ctl_topic = "joint_command_in" if args.relay else "joint_command"

    def affinity(mask: set[int]) -> Any:
        return (lambda: os.sched_setaffinity(0, mask)) if pin else None

    if pin:
        os.sched_setaffinity(0, rest_cpus)  # before rclpy.init: the DDS threads inherit it
    try:
        procs["sim_bridge"] = subprocess.Popen(
            [*node_command("sim_bridge"), "--ros-args", "--params-file", str(cfg / "sim_bridge.yaml"),
             "-p", "sync:=false", "-p", f"object:={args.object}", "-p", f"tracking:={tracking}"],
            env=env, stdout=files["sim_bridge"], stderr=subprocess.STDOUT, preexec_fn=affinity(rest_cpus))
        if args.relay:
            procs["command_relay"] = subprocess.Popen(
                [*node_command("command_relay"), "--ros-args", "-p", f"max_delay:={float(args.relay_delay)}",
                 "-p", f"drop_every:={int(args.relay_drop)}", "-p", f"seed:={args.seed}"],
                env=env, stdout=files["command_relay"], stderr=subprocess.STDOUT, preexec_fn=affinity(rest_cpus))
        procs["controller"] = subprocess.Popen(
            [*node_command("controller"), "--ros-args", "--params-file",
             str(cfg / "controller.yaml"), "-p", "sync:=false",
             "-p", f"controller:={args.controller}", "-p", f"object:={args.object}",
             "-p", f"torch_threads:={args.torch_threads}",
             *(["-r", f"joint_command:={ctl_topic}"] if args.relay else [])],
            env=env, stdout=files["controller"], stderr=subprocess.STDOUT, preexec_fn=affinity(ctl_cpus))

        rclpy.init(context=ctx, domain_id=dom)
        node = rclpy.create_node("bench_realtime", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        arrivals: dict[str, list[float]] = {"controller": [], "bridge": []}  #: middleware receipt times [s]
        callback_t: list[float] = []  #: [s] when this process's executor handed each controller message over
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

        def on_command(which: str) -> Any:
            def cb(_m: JointTrajectory, info: dict[str, Any]) -> None:
                now = time.perf_counter()
                if which == "controller":
                    callback_t.append(now)
                # the middleware's receipt time (system clock, taken by the DDS receive thread): free of
                # this process's own executor latency; perf_counter when the middleware gives none
                rx = int(info.get("received_timestamp", 0))
                arrivals[which].append(now + (rx * 1e-9 - time.time()) if rx > 0 else now)
            return cb

        # (a callback of two arguments gets the message info; rclpy's annotation knows only one)
        node.create_subscription(JointTrajectory, ctl_topic, cast(Any, on_command("controller")), reliable)
        if args.relay:
            node.create_subscription(JointTrajectory, "joint_command", cast(Any, on_command("bridge")), reliable)
        diags: dict[str, list[tuple[float, dict[str, str]]]] = {"controller": [], "sim_bridge": [],
                                                                "command_relay": []}
        keys = {"controller": "controller: waiter controller", "sim_bridge": "sim_bridge: simulated robot",
                "command_relay": "command_relay: network"}
        current: list[_Goal] = []  #: the goal running (at most one)
        run_goals: list[_Goal] = []

        def on_diag(m: DiagnosticArray) -> None:
            for who, key in keys.items():
                d = diagnostic_values(m, key)
                if d:
                    diags[who].append((time.perf_counter(), d))
                    if who == "controller" and current:
                        g = current[0]
                        g.statuses.append(d.get("status", ""))
                        if d.get("status") == "reached" and g.status_reached_s is None and diag_goal_is(d, g.goal):
                            g.status_reached_s = time.perf_counter() - g.t_wall

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, reliable)
        slips: list[tuple[float, float]] = []  #: (perf_counter, /sim/slip)
        obj_pose: list[tuple[float, np.ndarray]] = []  #: the newest (stamp, position in the tray frame)
        js: list[tuple[float, np.ndarray, np.ndarray]] = []  #: the newest (stamp, q, dq)

        def on_slip(m: Float64) -> None:
            slips.append((time.perf_counter(), float(m.data)))  # type: ignore[attr-defined]
            if current:
                current[0].slip_scalar_max = max(current[0].slip_scalar_max, float(m.data))  # type: ignore[attr-defined]

        def on_object(m: PoseStamped) -> None:
            p, _q, _f, stamp = pose_stamped_to_arrays(m)
            obj_pose[:] = [(stamp, p)]
            if current:
                current[0].watch.on_object_pose(stamp, p)

        def on_js(m: JointState) -> None:
            q, dq, stamp = joint_state_to_arrays(m, names)
            js[:] = [(stamp, q, dq)]
            if current:
                current[0].watch.on_joint_state(stamp, q, dq)

        node.create_subscription(Float64, "/sim/slip", on_slip, reliable)  # type: ignore[attr-defined]
        node.create_subscription(PoseStamped, "/sim/object_pose", on_object, reliable)
        node.create_subscription(JointState, "/joint_states", on_js, qos_profile_sensor_data)
        pub_goal = node.create_publisher(PoseStamped, "/goal_pose", 10)

        def alive() -> None:
            for name, p in procs.items():
                if p.poll() is not None:
                    raise CvmpcError(f"{name} exited with {p.returncode} (log: {logs[name]})")

        # wait until the controller commands (it holds the start at 50 Hz before any goal)
        t_end = time.monotonic() + args.startup_timeout
        while (len(arrivals["controller"]) < 25 or pub_goal.get_subscription_count() == 0 or not js or not obj_pose
               or (args.relay and len(arrivals["bridge"]) < 10) or not diags["sim_bridge"]):
            alive()
            if time.monotonic() > t_end:
                raise CvmpcError(f"no joint_command stream within {args.startup_timeout:g} s "
                                 f"(logs: {', '.join(str(p) for p in logs.values())})")
            ex.spin_once(timeout_sec=0.01)

        cpu0 = {n: _cpu_seconds(p.pid) for n, p in procs.items()}
        cpu0["bench"] = _self_cpu_seconds()
        busy0 = _machine_busy_seconds()
        t0 = time.perf_counter()
        i0 = {k: len(v) for k, v in arrivals.items()}
        ic0 = len(callback_t)
        n_diag0 = {k: len(v) for k, v in diags.items()}
        print(f"bench-realtime: {args.controller} / {args.object}, domain {dom}, {args.goals} goals (seed "
              f"{args.seed}, each after the previous one is reached, halted or {args.goal_timeout:g} s old)"
              + (f", through command_relay (delay up to {args.relay_delay * 1e3:g} ms, dropping every "
                 f"{args.relay_drop}th)" if args.relay else "") + " ...", flush=True)
        for i, g in enumerate(goals):
            gl = [round(float(x), 4) for x in g]
            stamp, _, _ = js[0]
            watch = GoalWatch(np.array(gl), panda, t_start=stamp, p_start=obj_pose[0][1].copy(),
                              period=0.02, clock_start=CLOCK_START, settle_steps=args.settle_steps)
            cur = _Goal(goal=gl, watch=watch, t_wall=time.perf_counter(), slip0=slips[-1][1] if slips else 0.0)
            current[:] = [cur]
            cur.slip_scalar_max = cur.slip0
            pub_goal.publish(pose_msg(np.array(gl), [1.0, 0.0, 0.0, 0.0], "world", 0.0))
            while True:
                alive()
                ex.spin_once(timeout_sec=0.005)
                age = time.perf_counter() - cur.t_wall
                last = diags["controller"][-1][1] if diags["controller"] else {}
                if cur.status_reached_s is not None and watch.settled:
                    cur.outcome = "reached"
                elif last.get("status") in HALTED and diags["controller"][-1][0] > cur.t_wall + 0.1:
                    cur.outcome = last["status"]
                elif age > args.goal_timeout:
                    cur.outcome = "timeout"
                if cur.outcome:
                    cur.duration_s = age
                    break
            run_goals.append(cur)
            rt_time = (watch.reached_at - watch.t_start) if cur.outcome == "reached" and watch.reached_at else None
            print(f"  goal {i + 1}/{len(goals)} {gl}: {cur.outcome}"
                  + (f" in {rt_time:.2f} s" if rt_time is not None else f" (tray {watch.dist * 1e3:.0f} mm away)")
                  + f", slip {watch.slip_max * 1e3:.2f} mm", flush=True)
        current.clear()
        wall = time.perf_counter() - t0
        cpu = {n: (_cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
        cpu["bench"] = (_self_cpu_seconds() - cpu0["bench"]) / wall
        cpu["other_processes"] = max((_machine_busy_seconds() - busy0) / wall - sum(cpu.values()), 0.0)
        arr = np.array(arrivals["controller"][i0["controller"]:])
        stats = period_stats(arr)
        stats_cb = period_stats(np.array(callback_t[ic0:]))
        stats_relayed = period_stats(np.array(arrivals["bridge"][i0["bridge"]:])) if args.relay else None
        windows = []
        c_diag = diags["controller"][n_diag0["controller"]:]
        for w0 in np.arange(0.0, wall, 10.0):
            sel = arr[(arr >= t0 + w0) & (arr < t0 + w0 + 10.0)]
            if sel.size > 2:
                ws_ = period_stats(sel)
                steps_w = [float(d.get("step_ms_p95", "nan")) for t, d in c_diag if t0 + w0 <= t < t0 + w0 + 10.0]
                windows.append({"from_s": float(w0), "p95_ms": ws_["p95_ms"], "max_ms": ws_["max_ms"],
                                "share_over_limit": ws_["share_over_limit"],
                                "controller_step_ms_p95": max(steps_w, default=math.nan)})
        # the counters after the measured window (they come at 1 Hz)
        nb = {k: len(diags[k]) for k in ("sim_bridge", "command_relay") if k in procs}
        t_flush = time.monotonic() + 1.5
        while any(len(diags[k]) == n for k, n in nb.items()) and time.monotonic() < t_flush:
            ex.spin_once(timeout_sec=0.05)

        def counters(who: str, keys_: Sequence[str]) -> dict[str, Any]:
            seen = diags[who]
            if not seen:
                return {}
            first = seen[max(n_diag0[who] - 1, 0)][1] if n_diag0[who] else {}
            last = seen[-1][1]
            return {k: int(last.get(k, "0")) - int(first.get(k, "0")) for k in keys_}

        b_last = diags["sim_bridge"][-1][1] if diags["sim_bridge"] else {}
        bridge = counters("sim_bridge", ("received", "rejected", "replaced", "timeouts")) | {
            "lag_ms": float(b_last.get("lag_ms", "nan")), "last_rejection": b_last.get("last_rejection", "")}
        relay: dict[str, Any] = {}
        if args.relay:
            r_last = diags["command_relay"][-1][1] if diags["command_relay"] else {}
            relay = counters("command_relay", ("received", "forwarded", "dropped", "reordered")) | {
                "send_late_ms_p95": float(r_last.get("send_late_ms_p95", "nan")),
                "send_late_ms_max": float(r_last.get("send_late_ms_max", "nan")),
                "max_delay_ms": args.relay_delay * 1e3, "drop_every": args.relay_drop}
        last = c_diag[-1][1] if c_diag else {}
        statuses = [d.get("status", "") for _, d in c_diag]
    finally:
        for name in ("controller", "command_relay", "sim_bridge"):  # the controller first: no stale halt
            if name in procs:
                interrupt([procs[name]])
        for f in files.values():
            f.close()
        rclpy.try_shutdown(context=ctx)
        if pin:
            os.sched_setaffinity(0, set(cpus))
        if old_range is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = old_range

    lock: list[Any] = []
    if not args.no_lockstep:
        print("lockstep reference (run_goal_sequence, in this process) ...", flush=True)
        lock = _lockstep(args, [np.array(g.goal) for g in run_goals], tracking, start)
    per_goal = []
    for i, rg in enumerate(run_goals):
        w = rg.watch
        rt = {"outcome": rg.outcome, "reached": rg.outcome == "reached",
              "time_s": (w.reached_at - w.t_start) if rg.outcome == "reached" and w.reached_at else None,
              "status_reached_s": rg.status_reached_s, "duration_s": rg.duration_s,
              "slip_mm": w.slip_max * 1e3, "slip_scalar_increase_mm": (rg.slip_scalar_max - rg.slip0) * 1e3,
              "final_distance_mm": w.dist * 1e3, "statuses": sorted(set(rg.statuses))}
        entry: dict[str, Any] = {"goal": rg.goal, "realtime": rt}
        if lock:
            ls = lock[i]
            entry["lockstep"] = ls.to_json() | {"slip_mm": ls.slip_m * 1e3}
            entry["difference"] = {
                "slip_mm": rt["slip_mm"] - ls.slip_m * 1e3,
                "time_s": rt["time_s"] - ls.time_s if rt["time_s"] is not None and ls.reached else None}
        per_goal.append(entry)

    def pmax(key: str) -> float:
        return max((float(d.get(key, "nan")) for _, d in c_diag), default=math.nan)

    result: dict[str, Any] = {
        "controller": args.controller, "object": args.object, "tracking": tracking, "start": start,
        "seed": args.seed, "goal_timeout_s": args.goal_timeout, "settle_steps": args.settle_steps,
        "relay": relay if args.relay else None,
        "seconds": wall,
        "goals": per_goal,
        "reached_realtime": sum(e["realtime"]["reached"] for e in per_goal),
        "reached_lockstep": sum(bool(e["lockstep"]["reached"]) for e in per_goal) if lock else None,
        "periods": stats,  # the controller's commands, by the middleware's receipt timestamps
        "periods_by_callback": stats_cb,  # the same, by when this process's executor ran the callback
        "periods_after_relay": stats_relayed,  # what the bridge gets (drops included), by receipt
        "controller_step_ms_median": float(last.get("step_ms_median", "nan")),
        "controller_step_ms_p95": float(last.get("step_ms_p95", "nan")),
        "controller_step_ms_p95_max": pmax("step_ms_p95"),
        "controller_step_ms_max": pmax("step_ms_max"),
        "controller_loop_rate_hz": float(last.get("loop_rate_hz", "nan")),
        # the controller's own publish times (steady clock, last 200 periods = 4 s, worst window;
        # windows that reach back before the measurement, into the start-up, left out)
        "controller_publish_period_ms_p95_max": max(
            (float(d.get("publish_period_ms_p95", "nan")) for t, d in c_diag if t >= t0 + 4.5), default=math.nan),
        "joint_state_age_ms_max": pmax("state_age_ms_max"),
        "statuses_seen": sorted(set(statuses)),
        "windows_10s": windows,
        "stale_halts": int(last.get("stale_halts", "0")),
        "reanchors": int(last.get("reanchors", "0")),
        "skipped_ticks": int(last.get("skipped_ticks", "0")),
        "tracking_error_rad_max": pmax("tracking_error_rad_max"),
        "max_slip_since_reset_mm": float(max(s for _, s in slips) * 1e3) if slips else float("nan"),
        "status_changes": [(round(t - t0, 2), d.get("status", ""), d.get("reason", ""))
                           for i, (t, d) in enumerate(c_diag)
                           if i == 0 or d.get("status") != c_diag[i - 1][1].get("status")],
        "bridge": bridge,
        "cpu_share": cpu,
        "cpu_count": os.cpu_count(),
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "torch_threads": args.torch_threads,
        "cpu_pinning": ({"controller": sorted(ctl_cpus), "others": sorted(rest_cpus)} if pin else "off"),
    }
    print_report(result)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    for path in logs.values():  # kept only when something failed
        path.unlink(missing_ok=True)
    return 0


def _f(x: float | None, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def print_report(r: dict[str, Any]) -> None:
    """The bench's figures as text (``r``: the JSON's content)."""
    lock = r["reached_lockstep"] is not None
    print("per goal (real time | lockstep reference; time: tray at the goal at rest, from the goal's start; "
          "slip: the object's largest distance on the tray from where it was at the goal's start):")
    head = f"{'#':>4}  {'goal [m]':26s}| {'real time':>12s} {'time [s]':>8s} {'slip [mm]':>9s} "
    if lock:
        head += f"| {'lockstep':>12s} {'time [s]':>8s} {'slip [mm]':>9s} | {'diff [s]':>8s} {'[mm]':>7s}"
    print(head)
    for i, e in enumerate(r["goals"]):
        rt = e["realtime"]
        g = "[" + ", ".join(f"{x:6.3f}" for x in e["goal"]) + "]"
        line = f"{i + 1:4d}  {g:26s}| {rt['outcome']:>12s} {_f(rt['time_s'], '8.2f'):>8s} {rt['slip_mm']:9.2f} "
        if lock:
            ls, df = e["lockstep"], e["difference"]
            line += (f"| {ls['failure'] or 'reached':>12s} {_f(ls['time_s'] if ls['reached'] else None, '8.2f'):>8s} "
                     f"{ls['slip_mm']:9.2f} | {_f(df['time_s'], '+8.2f'):>8s} {df['slip_mm']:+7.2f}")
        print(line)
    print(f"  reached: {r['reached_realtime']}/{len(r['goals'])} in real time"
          + (f", {r['reached_lockstep']}/{len(r['goals'])} in lockstep" if lock else "")
          + f"; largest slip since the reset {r['max_slip_since_reset_mm']:.2f} mm")
    if lock:
        print("  (the time to a goal hangs on the period the goal starts in — the approach's last centimetres are "
              "slow — so real-time times match the lockstep ones only roughly; the slips should agree)")
    s, cb = r["periods"], r["periods_by_callback"]
    ok = s["p95_ms"] <= PERIOD_LIMIT_MS
    print(f"controller's joint_command periods over {r['seconds']:.1f} s ({s['n_periods']} periods, "
          f"{s['mean_rate_hz']:.2f} Hz mean):")
    print(f"  median {s['median_ms']:.2f} ms   p95 {s['p95_ms']:.2f} ms   p99 {s['p99_ms']:.2f} ms   "
          f"max {s['max_ms']:.2f} ms   > {PERIOD_LIMIT_MS:g} ms: {s['share_over_limit'] * 100:.2f} %   "
          f"[{'OK' if ok else 'MISSED'}: target p95 <= {PERIOD_LIMIT_MS:g} ms]")
    print(f"  (by receipt at the middleware; by this process's callbacks: p95 {cb['p95_ms']:.2f} ms, "
          f"max {cb['max_ms']:.2f} ms)")
    if r["periods_after_relay"] is not None:
        a, rl = r["periods_after_relay"], r["relay"]
        print(f"  after command_relay (what the bridge gets): median {a['median_ms']:.2f} ms, p95 {a['p95_ms']:.2f} "
              f"ms, max {a['max_ms']:.2f} ms; relay: {rl.get('received', 0)} received, {rl.get('forwarded', 0)} "
              f"forwarded, {rl.get('dropped', 0)} dropped, {rl.get('reordered', 0)} reordered, sent up to "
              f"{rl['send_late_ms_max']:.2f} ms after the due time (p95 {rl['send_late_ms_p95']:.2f} ms)")
    print(f"  controller step (diagnostics): median {r['controller_step_ms_median']:.2f} ms, p95 "
          f"{r['controller_step_ms_p95']:.2f} ms (worst p95 {r['controller_step_ms_p95_max']:.2f} ms, max "
          f"{r['controller_step_ms_max']:.2f} ms); own publish period p95 up to "
          f"{r['controller_publish_period_ms_p95_max']:.2f} ms")
    print(f"  controller: statuses {', '.join(r['statuses_seen'])}; stale halts {r['stale_halts']} (max joint-state "
          f"age {r['joint_state_age_ms_max']:.0f} ms); re-anchored {r['reanchors']} times (max |q - q_desired| "
          f"{r['tracking_error_rad_max']:.4f} rad); {r['skipped_ticks']} ticks found their period sent")
    b = r["bridge"]
    print(f"  sim_bridge (JTC): {b.get('received', 0)} trajectories received, {b.get('rejected', 0)} rejected"
          + (f" (last: {b['last_rejection']})" if b.get("rejected") else "")
          + f", {b.get('replaced', 0)} replaced, {b.get('timeouts', 0)} command timeouts, real-time lag "
            f"{b['lag_ms']:.0f} ms")
    w = r["windows_10s"]
    print("  p95 per 10 s: " + ", ".join(f"{x['p95_ms']:.1f}" for x in w) + " ms; controller step p95 "
          + ", ".join(f"{x['controller_step_ms_p95']:.1f}" for x in w) + " ms")
    c = r["cpu_share"]
    print("  CPU [cores]: " + ", ".join(f"{k} {v:.2f}" for k, v in c.items()) + f" of {r['cpu_count']}; load "
          f"average {r['loadavg_before'][0]:.2f} before, {r['loadavg_after'][0]:.2f} after")
