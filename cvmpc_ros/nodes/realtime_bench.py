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
bridge's JTC counters and the CPU time each process used. ``--robot`` runs all of it (both nodes and
the lockstep reference) on another robot profile (e.g. fr3).

The logic (the configuration and node commands, the goal judgement and bookkeeping, the statistics)
is :mod:`cvmpc_ros.evaluation.realtime`'s, the JSON and the text report
:mod:`cvmpc_ros.evaluation.realtime_report`'s; this file starts the processes, subscribes, feeds
what comes to the log and sends the goals.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from cvmpc_ros.errors import CvmpcError
from cvmpc_ros.evaluation.realtime import (  # re-exported: the names this module always had
    HALTED,
    PERIOD_LIMIT_MS,
    BenchConfig,
    GoalWatch,
    diag_goal_is,
    period_stats,
)
from cvmpc_ros.evaluation.realtime_report import print_report
from cvmpc_ros.nodes.processes import interrupt, node_command

__all__ = ["HALTED", "PERIOD_LIMIT_MS", "GoalWatch", "diag_goal_is", "period_stats", "print_report", "run"]


def _lockstep(cfg: BenchConfig, goals: list[np.ndarray], tracking: str, start: str) -> list[Any]:
    """run_goal_sequence of the goals, with the controller node's noise seed."""
    import torch

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.control.motion_bounds import bounds_costs
    from cvmpc_ros.evaluation.runner import node_bounds
    from cvmpc_ros.evaluation.sequence import run_goal_sequence
    from cvmpc_ros.objects import load_object
    from cvmpc_ros.robot.model import build_robot_model
    from sim_bridge.simulator import Simulator

    torch.set_num_threads(cfg.torch_threads)
    obj = load_object(cfg.object)
    robot = build_robot_model(cfg.robot)
    bounds = node_bounds(robot)  # the controller node's, as in real time (the check and the cost)
    ctl = make_controller(cfg.controller, obj, panda=robot, extra_costs=bounds_costs(bounds))
    sim = Simulator(obj, robot=cfg.robot, tracking=tracking)
    return run_goal_sequence(ctl, sim, obj, goals, start=start, seed=ctl.mppi.config.seed,
                             time_limit_per_goal=cfg.goal_timeout, settle_steps=cfg.settle_steps,
                             bounds=bounds)


def run(args: argparse.Namespace) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.control.assembly import ControllerNodeConfig
    from cvmpc_ros.evaluation import realtime_report as rep
    from cvmpc_ros.evaluation.realtime import DIAG_NAMES, BenchLog, CpuMeter, cpu_split, node_commands
    from cvmpc_ros.evaluation.sequence import sequence_goals
    from cvmpc_ros.nodes import conversions as cv
    from cvmpc_ros.paths import config_dir
    from cvmpc_ros.robot.model import build_robot_model
    from cvmpc_ros.yamlio import load_yaml
    from sim_bridge.simulator import CLOCK_START

    cfg = BenchConfig.from_args(args, os.getpid())
    conf = config_dir()
    if cfg.step_budget is None:  # the params file's, so that the report says what ran
        cfg = dataclasses.replace(
            cfg, step_budget=ControllerNodeConfig.from_params_file(conf / "controller.yaml").step_budget)
    bridge_params = load_yaml(conf / "sim_bridge.yaml").get("sim_bridge", {}).get("ros__parameters", {})
    tracking, start = str(bridge_params.get("tracking", "computed_torque")), str(bridge_params.get("start", "center"))
    goals = sequence_goals(cfg.goals, cfg.seed, start, robot=cfg.robot)
    panda = build_robot_model(cfg.robot)
    names = list(panda.config.joint_names)
    env = dict(os.environ, ROS_DOMAIN_ID=str(cfg.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    commands = node_commands(cfg, conf, tracking, node_command)
    log_dir = Path(os.environ.get("TMPDIR", "/tmp"))
    logs = {name: (log_dir / f"cvmpc_bench_realtime_{os.getpid()}_{name}.log") for name in commands}
    files = {name: open(path, "wb") for name, path in logs.items()}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    old_range = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    load_before = os.getloadavg()
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin, ctl_cpus, rest_cpus = cpu_split(cpus, cfg.pin)
    log = BenchLog(relay=cfg.relay)

    def affinity(mask: set[int]) -> Any:
        return (lambda: os.sched_setaffinity(0, mask)) if pin else None

    if pin:
        os.sched_setaffinity(0, rest_cpus)  # before rclpy.init: the DDS threads inherit it
    try:
        for name, cmd in commands.items():
            procs[name] = subprocess.Popen(cmd, env=env, stdout=files[name], stderr=subprocess.STDOUT,
                                           preexec_fn=affinity(ctl_cpus if name == "controller" else rest_cpus))
        rclpy.init(context=ctx, domain_id=cfg.domain)
        node = rclpy.create_node("bench_realtime", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

        def on_command(which: str) -> Any:
            def cb(_m: JointTrajectory, info: dict[str, Any]) -> None:
                # the middleware's receipt time (system clock, taken by the DDS receive thread)
                log.on_command(which, time.perf_counter(), int(info.get("received_timestamp", 0)), time.time())
            return cb

        def on_diag(m: DiagnosticArray) -> None:
            for who, key in DIAG_NAMES.items():
                d = cv.diagnostic_values(m, key)
                if d:
                    log.on_diagnostics(who, d, time.perf_counter())

        def on_slip(m: Float64) -> None:
            log.on_slip(time.perf_counter(), float(m.data))  # type: ignore[attr-defined]

        def on_object(m: PoseStamped) -> None:
            p, _q, _f, stamp = cv.pose_stamped_to_arrays(m)
            log.on_object_pose(stamp, p)

        def on_js(m: JointState) -> None:
            q, dq, stamp = cv.joint_state_to_arrays(m, names)
            log.on_joint_state(stamp, q, dq)

        # (a callback of two arguments gets the message info; rclpy's annotation knows only one)
        node.create_subscription(JointTrajectory, cfg.command_topic, cast(Any, on_command("controller")), reliable)
        if cfg.relay:
            node.create_subscription(JointTrajectory, "joint_command", cast(Any, on_command("bridge")), reliable)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, reliable)
        node.create_subscription(Float64, "/sim/slip", on_slip, reliable)  # type: ignore[attr-defined]
        node.create_subscription(PoseStamped, "/sim/object_pose", on_object, reliable)
        node.create_subscription(JointState, "/joint_states", on_js, qos_profile_sensor_data)
        pub_goal = node.create_publisher(PoseStamped, "/goal_pose", 10)

        def alive() -> None:
            for name, p in procs.items():
                if p.poll() is not None:
                    raise CvmpcError(f"{name} exited with {p.returncode} (log: {logs[name]})")

        # wait until the controller commands (it holds the start at 50 Hz before any goal)
        t_end = time.monotonic() + cfg.startup_timeout
        while not log.ready() or pub_goal.get_subscription_count() == 0:
            alive()
            if time.monotonic() > t_end:
                raise CvmpcError(f"no joint_command stream within {cfg.startup_timeout:g} s "
                                 f"(logs: {', '.join(str(p) for p in logs.values())})")
            ex.spin_once(timeout_sec=0.01)

        cpu = CpuMeter({n: p.pid for n, p in procs.items()})
        log.start(time.perf_counter())
        print(rep.header_line(cfg), flush=True)
        for i, g in enumerate(goals):
            cur = log.start_goal(g, panda, time.perf_counter(), cfg.settle_steps, clock_start=CLOCK_START)
            pub_goal.publish(cv.to_pose_stamped(np.array(cur.goal), [1.0, 0.0, 0.0, 0.0], "world", 0.0))
            while True:
                alive()
                ex.spin_once(timeout_sec=0.005)
                if log.goal_over(time.perf_counter(), cfg.goal_timeout):
                    break
            print(rep.goal_line(i, len(goals), cur), flush=True)
        wall = time.perf_counter() - log.t0
        shares = cpu.shares(wall)
        periods, c_diag = log.periods(wall), log.controller_diags()
        # the counters after the measured window (they come at 1 Hz)
        nb = {k: len(log.diags[k]) for k in ("sim_bridge", "command_relay") if k in procs}
        t_flush = time.monotonic() + 1.5
        while any(len(log.diags[k]) == n for k, n in nb.items()) and time.monotonic() < t_flush:
            ex.spin_once(timeout_sec=0.05)
        bridge, relay = log.bridge_figures(), log.relay_figures(cfg)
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
    if cfg.lockstep:
        print("lockstep reference (run_goal_sequence, in this process) ...", flush=True)
        lock = _lockstep(cfg, [np.array(g.goal) for g in log.runs], tracking, start)
    machine = {"cpu_share": shares, "cpu_count": os.cpu_count(), "loadavg_before": list(load_before),
               "loadavg_after": list(os.getloadavg())}
    result = rep.build_result(
        cfg, tracking=tracking, start=start, wall=wall, goals=rep.goal_entries(log.runs, lock), lockstep=bool(lock),
        periods=periods, c_diag=c_diag, t0=log.t0, slips=log.slips, bridge=bridge, relay=relay, machine=machine,
        pinning={"controller": sorted(ctl_cpus), "others": sorted(rest_cpus)} if pin else "off")
    print_report(result)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    for path in logs.values():  # kept only when something failed
        path.unlink(missing_ok=True)
    return 0
