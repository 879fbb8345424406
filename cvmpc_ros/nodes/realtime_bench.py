"""The real-time bench (``cvmpc bench-realtime``): does the 50 Hz loop hold with the simulator beside it?

Starts ``sim_bridge`` (real-time mode) and ``controller`` as subprocesses on a private ROS domain
(localhost discovery), sends a far goal every few seconds, and records in this process the arrival
time of every ``joint_command``. Prints the median / p95 / max command period and the share of
periods over 22 ms (the target: p95 <= 22 ms over 60 s), with the controller's own step times
from ``/diagnostics`` and the CPU time each process used.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from cvmpc_ros.errors import CvmpcError, InputError
from cvmpc_ros.nodes.processes import interrupt, node_command

PERIOD_LIMIT_MS = 22.0  #: [ms] a command period above this is late (the issue's target for p95)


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


def run(args: argparse.Namespace) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    from trajectory_msgs.msg import JointTrajectory

    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.nodes.conversions import diagnostic_values, to_pose_stamped
    from cvmpc_ros.paths import config_dir

    if args.seconds <= 0 or args.goal_every <= 0:
        raise InputError("--seconds and --goal-every must be > 0")
    dom = args.domain if args.domain is not None else 150 + os.getpid() % 50
    if not 0 <= dom <= 232:
        raise InputError(f"--domain must be in 0..232, got {dom}")
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    cfg = config_dir()
    log_dir = Path(os.environ.get("TMPDIR", "/tmp"))
    logs = {name: (log_dir / f"cvmpc_bench_realtime_{os.getpid()}_{name}.log") for name in ("sim_bridge", "controller")}
    files = {name: open(path, "wb") for name, path in logs.items()}
    procs: dict[str, subprocess.Popen[bytes]] = {}
    old_range = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    load_before = os.getloadavg()
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = args.pin == "auto" and len(cpus) >= 2
    ctl_cpus, rest_cpus = ({cpus[-1]}, set(cpus[:-1])) if pin else (set(cpus), set(cpus))

    def affinity(mask: set[int]) -> Any:
        return (lambda: os.sched_setaffinity(0, mask)) if pin else None

    if pin:
        os.sched_setaffinity(0, rest_cpus)  # before rclpy.init: the DDS threads inherit it
    try:
        procs["sim_bridge"] = subprocess.Popen(
            [*node_command("sim_bridge"), "--ros-args", "--params-file", str(cfg / "sim_bridge.yaml"),
             "-p", "sync:=false", "-p", f"object:={args.object}"],
            env=env, stdout=files["sim_bridge"], stderr=subprocess.STDOUT, preexec_fn=affinity(rest_cpus))
        procs["controller"] = subprocess.Popen(
            [*node_command("controller"), "--ros-args", "--params-file",
             str(cfg / "controller.yaml"), "-p", "sync:=false", "-p", "use_sim_time:=true",
             "-p", f"controller:={args.controller}", "-p", f"object:={args.object}",
             "-p", f"torch_threads:={args.torch_threads}"],
            env=env, stdout=files["controller"], stderr=subprocess.STDOUT, preexec_fn=affinity(ctl_cpus))

        rclpy.init(context=ctx, domain_id=dom)
        node = rclpy.create_node("bench_realtime", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        arrivals: list[float] = []  #: [s] when the middleware received each joint_command (its timestamp)
        callback_t: list[float] = []  #: [s] when this process's executor handed it over (perf_counter)
        diags: list[dict[str, str]] = []
        slips: list[float] = []
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        def on_command(_m: JointTrajectory, info: dict[str, Any]) -> None:
            callback_t.append(time.perf_counter())
            # the middleware's receipt time (system clock, taken by the DDS receive thread): free of
            # this process's own executor latency; perf_counter when the middleware gives none
            rx = int(info.get("received_timestamp", 0))
            arrivals.append(time.perf_counter() + (rx * 1e-9 - time.time()) if rx > 0 else callback_t[-1])

        # (a callback of two arguments gets the message info; rclpy's annotation knows only one)
        node.create_subscription(JointTrajectory, "joint_command", cast(Any, on_command), reliable)
        bridge_diags: list[dict[str, str]] = []
        diag_t: list[float] = []

        def on_diag(m: DiagnosticArray) -> None:
            d = diagnostic_values(m, "controller: waiter controller")
            if d:
                diags.append(d)
                diag_t.append(time.perf_counter())
            d = diagnostic_values(m, "sim_bridge: simulated robot")
            if d:
                bridge_diags.append(d)

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, reliable)
        slip_t: list[float] = []

        def on_slip(m: Float64) -> None:
            slips.append(float(m.data))  # type: ignore[attr-defined]
            slip_t.append(time.perf_counter())

        node.create_subscription(Float64, "/sim/slip", on_slip,  # type: ignore[attr-defined]
                                 reliable)
        pub_goal = node.create_publisher(PoseStamped, "/goal_pose", 10)

        def alive() -> None:
            for name, p in procs.items():
                if p.poll() is not None:
                    raise CvmpcError(f"{name} exited with {p.returncode} (log: {logs[name]})")

        # wait until the controller commands (it holds the start at 50 Hz before any goal)
        t_end = time.monotonic() + args.startup_timeout
        while len(arrivals) < 25 or pub_goal.get_subscription_count() == 0:
            alive()
            if time.monotonic() > t_end:
                raise CvmpcError(f"no joint_command stream within {args.startup_timeout:g} s "
                                 f"(logs: {logs['controller']}, {logs['sim_bridge']})")
            ex.spin_once(timeout_sec=0.01)

        ws = load_workspace()
        rng = np.random.default_rng(args.seed)
        prev = np.array([0.5, 0.0, 0.45])  # [m] the tray at the 'center' start
        goals: list[list[float]] = []
        cpu0 = {n: _cpu_seconds(p.pid) for n, p in procs.items()}
        cpu0["bench"] = _self_cpu_seconds()
        busy0 = _machine_busy_seconds()
        t0 = time.perf_counter()
        i0 = len(arrivals)
        ic0 = len(callback_t)
        n_diag0 = len(diags)
        nb0 = max(len(bridge_diags) - 1, 0)
        next_goal = t0
        print(f"bench-realtime: {args.controller} / {args.object}, domain {dom}, measuring {args.seconds:g} s "
              f"(a far goal every {args.goal_every:g} s) ...", flush=True)
        while (now := time.perf_counter()) - t0 < args.seconds:
            if now >= next_goal:
                g = ws.sample(rng, prev)
                prev = g
                goals.append([round(float(x), 4) for x in g])
                pub_goal.publish(to_pose_stamped(g, [1.0, 0.0, 0.0, 0.0], "world", 0.0))
                next_goal += args.goal_every
            alive()
            ex.spin_once(timeout_sec=0.005)
        wall = time.perf_counter() - t0
        cpu = {n: (_cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
        cpu["bench"] = (_self_cpu_seconds() - cpu0["bench"]) / wall
        cpu["other_processes"] = max((_machine_busy_seconds() - busy0) / wall - sum(cpu.values()), 0.0)
        arr = np.array(arrivals[i0:])
        stats = period_stats(arr)
        stats_cb = period_stats(np.array(callback_t[ic0:]))
        windows = []
        for w0 in np.arange(0.0, wall, 10.0):
            sel = arr[(arr >= t0 + w0) & (arr < t0 + w0 + 10.0)]
            if sel.size > 2:
                ws_ = period_stats(sel)
                steps_w = [float(d.get("step_ms_p95", "nan")) for t, d in zip(diag_t, diags, strict=True)
                           if t0 + w0 <= t < t0 + w0 + 10.0]
                windows.append({"from_s": float(w0), "p95_ms": ws_["p95_ms"], "max_ms": ws_["max_ms"],
                                "share_over_limit": ws_["share_over_limit"],
                                "controller_step_ms_p95": max(steps_w, default=math.nan)})
        d_run = diags[n_diag0:]
        t_flush = time.monotonic() + 1.5  # the bridge's counters after the measured window (1 Hz)
        nb = len(bridge_diags)
        while len(bridge_diags) == nb and time.monotonic() < t_flush:
            ex.spin_once(timeout_sec=0.05)
        b_last = bridge_diags[-1] if bridge_diags else {}
        b_first = bridge_diags[nb0] if len(bridge_diags) > nb0 else {}

        def b_count(key: str) -> int:
            return int(b_last.get(key, "0")) - int(b_first.get(key, "0"))
        last = d_run[-1] if d_run else {}
        statuses = [d.get("status", "") for d in d_run]
        result: dict[str, Any] = {
            "controller": args.controller,
            "object": args.object,
            "seconds": wall,
            "goal_every_s": args.goal_every,
            "goals": goals,
            "periods": stats,  # by the middleware's receipt timestamps
            "periods_by_callback": stats_cb,  # by when this process's executor ran the callback
            "controller_step_ms_median": float(last.get("step_ms_median", "nan")),
            "controller_step_ms_p95": float(last.get("step_ms_p95", "nan")),
            "controller_loop_rate_hz": float(last.get("loop_rate_hz", "nan")),
            # the controller's own publish times (steady clock, last 200 periods = 4 s, worst window;
            # windows that reach back before the measurement, into the start-up, left out)
            "controller_publish_period_ms_p95_max": max(
                (float(d.get("publish_period_ms_p95", "nan")) for t, d in zip(diag_t, diags, strict=True)
                 if t >= t0 + 4.5), default=math.nan),
            # how late after its deadline the controller handed each command to DDS (last 200, worst window)
            "controller_output_late_ms_p95_max": max(
                (float(d.get("output_late_ms_p95", "nan")) for t, d in zip(diag_t, diags, strict=True)
                 if t >= t0 + 4.5), default=math.nan),
            "joint_state_age_ms_max": max((float(d.get("state_age_ms_max", "nan")) for d in d_run), default=math.nan),
            "statuses_seen": sorted(set(statuses)),
            "windows_10s": windows,
            "stale_halts": int(last.get("stale_halts", "0")),
            "reanchors": int(last.get("reanchors", "0")),
            "fallbacks": int(last.get("fallbacks", "0")),
            "tracking_error_rad_max": max((float(d.get("tracking_error_rad_max", "nan")) for d in d_run),
                                          default=math.nan),
            "max_slip_mm": float(max(slips) * 1e3) if slips else float("nan"),
            # [s] since the start of the measurement: when the slip first exceeded 2 cm (the success
            # limit), and every controller status change
            "slip_over_2cm_at_s": next((t - t0 for t, v in zip(slip_t, slips, strict=True) if v > 0.02 and t >= t0),
                                       None),
            "status_changes": [(round(t - t0, 2), d.get("status", ""), d.get("reason", ""))
                               for i, (t, d) in enumerate(zip(diag_t, diags, strict=True))
                               if t >= t0 and (i == 0 or d.get("status") != diags[i - 1].get("status"))],
            "bridge": {k: b_count(k) for k in ("received", "rejected", "replaced", "timeouts")}
                      | {"lag_ms": float(b_last.get("lag_ms", "nan")),
                         "last_rejection": b_last.get("last_rejection", "")},
            "cpu_share": cpu,
            "cpu_count": os.cpu_count(),
            "loadavg_before": list(load_before),
            "loadavg_after": list(os.getloadavg()),
            "torch_threads": args.torch_threads,
            "cpu_pinning": ({"controller": sorted(ctl_cpus), "sim_bridge_and_bench": sorted(rest_cpus)}
                            if pin else "off"),
        }
        ok = stats["p95_ms"] <= PERIOD_LIMIT_MS
        print(f"joint_command periods over {wall:.1f} s ({stats['n_periods']} periods, "
              f"{stats['mean_rate_hz']:.2f} Hz mean):")
        print(f"  median {stats['median_ms']:.2f} ms   p95 {stats['p95_ms']:.2f} ms   p99 {stats['p99_ms']:.2f} ms   "
              f"max {stats['max_ms']:.2f} ms   > {PERIOD_LIMIT_MS:g} ms: {stats['share_over_limit'] * 100:.2f} %   "
              f"[{'OK' if ok else 'MISSED'}: target p95 <= {PERIOD_LIMIT_MS:g} ms]")
        print(f"  (by receipt at the middleware; by this process's callbacks: p95 {stats_cb['p95_ms']:.2f} ms, "
              f"max {stats_cb['max_ms']:.2f} ms)")
        print(f"  controller step (diagnostics): median {result['controller_step_ms_median']:.2f} ms, "
              f"p95 {result['controller_step_ms_p95']:.2f} ms; statuses {', '.join(result['statuses_seen'])}; "
              f"stale halts {result['stale_halts']} (max joint-state age "
              f"{result['joint_state_age_ms_max']:.0f} ms); max slip {result['max_slip_mm']:.2f} mm")
        print(f"  controller's own publish period: p95 up to {result['controller_publish_period_ms_p95_max']:.2f} "
              f"ms (4 s windows; the rest of the period jitter is delivery to this process); commands left up to "
              f"{result['controller_output_late_ms_p95_max']:.2f} ms after their deadline (p95)")
        print(f"  controller re-anchored to the measured state {result['reanchors']} times (max |q - q_target| "
              f"{result['tracking_error_rad_max']:.3f} rad); {result['fallbacks']} periods sent from the previous "
              f"step's plan (the step overran)")
        b = result["bridge"]
        print(f"  sim_bridge (JTC): {b['received']} trajectories received, {b['rejected']} rejected"
              + (f" (last: {b['last_rejection']})" if b["rejected"] else "")
              + f", {b['replaced']} replaced, {b['timeouts']} command timeouts, real-time lag {b['lag_ms']:.0f} ms")
        print("  p95 per 10 s: " + ", ".join(f"{w['p95_ms']:.1f}" for w in windows) + " ms; controller step p95 "
              + ", ".join(f"{w['controller_step_ms_p95']:.1f}" for w in windows) + " ms")
        print(f"  CPU [cores]: sim_bridge {cpu['sim_bridge']:.2f}, controller {cpu['controller']:.2f}, "
              f"bench {cpu['bench']:.2f}, other processes {cpu['other_processes']:.2f} of {os.cpu_count()}; "
              f"load average {load_before[0]:.2f} before, {result['loadavg_after'][0]:.2f} after")
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2) + "\n")
            print(f"wrote {args.json}")
        for path in logs.values():  # kept only when something failed
            path.unlink(missing_ok=True)
        return 0
    finally:
        for p in reversed(list(procs.values())):  # the controller first: no stale halt at the end
            interrupt([p])
        for f in files.values():
            f.close()
        rclpy.try_shutdown(context=ctx)
        if pin:
            os.sched_setaffinity(0, set(cpus))
        if old_range is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = old_range
