"""The real-time bench's figures (ROS-free): the JSON result from what :class:`~cvmpc_ros.evaluation.
realtime.BenchLog` saw and the lockstep reference, and the text report (``cvmpc bench-realtime``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from cvmpc_ros.evaluation.realtime import PERIOD_LIMIT_MS, BenchConfig, GoalRun


def goal_entries(runs: Sequence[GoalRun], lock: Sequence[Any]) -> list[dict[str, Any]]:
    """Per goal: the real-time figures and, with a lockstep reference (one
    :class:`~cvmpc_ros.evaluation.metrics.EpisodeResult` per goal), its figures and the differences."""
    out = []
    for i, rg in enumerate(runs):
        w = rg.watch
        rt = {"outcome": rg.outcome, "reached": rg.outcome == "reached", "time_s": rg.time_s,
              "status_reached_s": rg.status_reached_s, "duration_s": rg.duration_s,
              "slip_mm": w.slip_max * 1e3, "slip_scalar_increase_mm": (rg.slip_scalar_max - rg.slip0) * 1e3,
              "final_distance_mm": w.dist * 1e3, "statuses": sorted(set(rg.statuses)),
              "q_start": rg.q_start, "q_end": rg.q_end}
        entry: dict[str, Any] = {"goal": rg.goal, "realtime": rt}
        if lock:
            ls = lock[i]
            entry["lockstep"] = ls.to_json() | {"slip_mm": ls.slip_m * 1e3}
            entry["difference"] = {
                "slip_mm": rt["slip_mm"] - ls.slip_m * 1e3,
                "time_s": rt["time_s"] - ls.time_s if rt["time_s"] is not None and ls.reached else None}
        out.append(entry)
    return out


def build_result(cfg: BenchConfig, *, tracking: str, start: str, wall: float, goals: list[dict[str, Any]],
                 lockstep: bool, periods: dict[str, Any], c_diag: Sequence[tuple[float, dict[str, str]]], t0: float,
                 slips: Sequence[tuple[float, float]], bridge: dict[str, Any], relay: dict[str, Any],
                 machine: dict[str, Any], pinning: Any) -> dict[str, Any]:
    """The bench's JSON: ``goals`` from :func:`goal_entries`, ``periods`` from
    :meth:`~cvmpc_ros.evaluation.realtime.BenchLog.periods`, ``c_diag`` the controller's statuses in
    the window that started at ``t0`` [s], ``machine`` the CPU share, count and load entries,
    ``pinning`` the CPUs of the controller and the others (or 'off')."""
    last = c_diag[-1][1] if c_diag else {}
    statuses = [d.get("status", "") for _, d in c_diag]

    def pmax(key: str) -> float:
        return max((float(d.get(key, "nan")) for _, d in c_diag), default=math.nan)

    return {
        "controller": cfg.controller, "object": cfg.object, "robot": cfg.robot, "tracking": tracking, "start": start,
        "seed": cfg.seed, "goal_timeout_s": cfg.goal_timeout, "settle_steps": cfg.settle_steps,
        "relay": relay if cfg.relay else None,
        "seconds": wall,
        "goals": goals,
        "reached_realtime": sum(e["realtime"]["reached"] for e in goals),
        "reached_lockstep": sum(bool(e["lockstep"]["reached"]) for e in goals) if lockstep else None,
        "periods": periods["periods"],  # the controller's commands, by the middleware's receipt timestamps
        "periods_by_callback": periods["periods_by_callback"],  # the same, by when this process's executor ran
        "periods_after_relay": periods["periods_after_relay"],  # what the bridge gets (drops included), by receipt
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
        "windows_10s": periods["windows_10s"],
        "stale_halts": int(last.get("stale_halts", "0")),
        "reanchors": int(last.get("reanchors", "0")),
        "skipped_ticks": int(last.get("skipped_ticks", "0")),
        "steps": int(last.get("steps", "0")),
        "short_steps": int(last.get("short_steps", "0")),  # steps the budget cut an iteration from
        "step_budget_s": cfg.step_budget,
        "tracking_error_rad_max": pmax("tracking_error_rad_max"),
        "max_slip_since_reset_mm": float(max(s for _, s in slips) * 1e3) if slips else float("nan"),
        "status_changes": [(round(t - t0, 2), d.get("status", ""), d.get("reason", ""))
                           for i, (t, d) in enumerate(c_diag)
                           if i == 0 or d.get("status") != c_diag[i - 1][1].get("status")],
        "bridge": bridge,
        **machine,
        "machine_shared": machine_shared(machine.get("cpu_share", {})),
        "torch_threads": cfg.torch_threads,
        "cpu_pinning": pinning,
    }


#: [cores] other processes' CPU use during a run above which its timing figures are not the
#: controller's alone (the bench's own processes: controller, sim_bridge, relay, bench)
SHARED_CPU_CORES = 0.15


def machine_shared(cpu_share: dict[str, float]) -> bool:
    """Whether other processes took at least :data:`SHARED_CPU_CORES` of the CPU during the run."""
    return float(cpu_share.get("other_processes", 0.0)) >= SHARED_CPU_CORES


def header_line(cfg: BenchConfig) -> str:
    """The line the bench starts its measurement with."""
    return (f"bench-realtime: {cfg.controller} / {cfg.object} on {cfg.robot}, domain {cfg.domain}, {cfg.goals} goals "
            f"(seed {cfg.seed}, each after the previous one is reached, halted or {cfg.goal_timeout:g} s old)"
            + (f", through command_relay (delay up to {cfg.relay_delay * 1e3:g} ms, dropping every "
               f"{cfg.relay_drop}th)" if cfg.relay else "") + " ...")


def goal_line(i: int, n: int, rg: GoalRun) -> str:
    """The progress line of goal ``i`` (0-based) of ``n`` once it is over."""
    t, w = rg.time_s, rg.watch
    return (f"  goal {i + 1}/{n} {rg.goal}: {rg.outcome}"
            + (f" in {t:.2f} s" if t is not None else f" (tray {w.dist * 1e3:.0f} mm away)")
            + f", slip {w.slip_max * 1e3:.2f} mm")


def _f(x: float | None, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def report_lines(r: dict[str, Any]) -> list[str]:
    """The bench's figures as text (``r``: the JSON's content)."""
    out = []
    lock = r["reached_lockstep"] is not None
    out.append("per goal (real time | lockstep reference; time: tray at the goal at rest, from the goal's start; "
               "slip: the object's largest distance on the tray from where it was at the goal's start):")
    head = f"{'#':>4}  {'goal [m]':26s}| {'real time':>12s} {'time [s]':>8s} {'slip [mm]':>9s} "
    if lock:
        head += f"| {'lockstep':>12s} {'time [s]':>8s} {'slip [mm]':>9s} | {'diff [s]':>8s} {'[mm]':>7s}"
    out.append(head)
    for i, e in enumerate(r["goals"]):
        rt = e["realtime"]
        g = "[" + ", ".join(f"{x:6.3f}" for x in e["goal"]) + "]"
        line = f"{i + 1:4d}  {g:26s}| {rt['outcome']:>12s} {_f(rt['time_s'], '8.2f'):>8s} {rt['slip_mm']:9.2f} "
        if lock:
            ls, df = e["lockstep"], e["difference"]
            line += (f"| {ls['failure'] or 'reached':>12s} {_f(ls['time_s'] if ls['reached'] else None, '8.2f'):>8s} "
                     f"{ls['slip_mm']:9.2f} | {_f(df['time_s'], '+8.2f'):>8s} {df['slip_mm']:+7.2f}")
        out.append(line)
    out.append(f"  reached: {r['reached_realtime']}/{len(r['goals'])} in real time"
               + (f", {r['reached_lockstep']}/{len(r['goals'])} in lockstep" if lock else "")
               + f"; largest slip since the reset {r['max_slip_since_reset_mm']:.2f} mm")
    if lock:
        out.append("  (the time to a goal hangs on the period the goal starts in — the approach's last centimetres "
                   "are slow — so real-time times match the lockstep ones only roughly; the slips should agree)")
    s, cb = r["periods"], r["periods_by_callback"]
    ok = s["p95_ms"] <= PERIOD_LIMIT_MS
    out.append(f"controller's joint_command periods over {r['seconds']:.1f} s ({s['n_periods']} periods, "
               f"{s['mean_rate_hz']:.2f} Hz mean):")
    out.append(f"  median {s['median_ms']:.2f} ms   p95 {s['p95_ms']:.2f} ms   p99 {s['p99_ms']:.2f} ms   "
               f"max {s['max_ms']:.2f} ms   > {PERIOD_LIMIT_MS:g} ms: {s['share_over_limit'] * 100:.2f} %   "
               f"[{'OK' if ok else 'MISSED'}: target p95 <= {PERIOD_LIMIT_MS:g} ms]")
    out.append(f"  (by receipt at the middleware; by this process's callbacks: p95 {cb['p95_ms']:.2f} ms, "
               f"max {cb['max_ms']:.2f} ms)")
    if r["periods_after_relay"] is not None:
        a, rl = r["periods_after_relay"], r["relay"]
        out.append(f"  after command_relay (what the bridge gets): median {a['median_ms']:.2f} ms, p95 "
                   f"{a['p95_ms']:.2f} ms, max {a['max_ms']:.2f} ms; relay: {rl.get('received', 0)} received, "
                   f"{rl.get('forwarded', 0)} forwarded, {rl.get('dropped', 0)} dropped, {rl.get('reordered', 0)} "
                   f"reordered, sent up to {rl['send_late_ms_max']:.2f} ms after the due time (p95 "
                   f"{rl['send_late_ms_p95']:.2f} ms)")
    out.append(f"  controller step (diagnostics): median {r['controller_step_ms_median']:.2f} ms, p95 "
               f"{r['controller_step_ms_p95']:.2f} ms (worst p95 {r['controller_step_ms_p95_max']:.2f} ms, max "
               f"{r['controller_step_ms_max']:.2f} ms); own publish period p95 up to "
               f"{r['controller_publish_period_ms_p95_max']:.2f} ms")
    budget = r.get("step_budget_s")
    out.append(f"  step budget {budget * 1e3:g} ms: {r.get('short_steps', 0)} of {r.get('steps', 0)} steps ran fewer "
               f"MPPI iterations" if budget else "  no step budget: every step ran every MPPI iteration")
    out.append(f"  controller: statuses {', '.join(r['statuses_seen'])}; stale halts {r['stale_halts']} (max "
               f"joint-state age {r['joint_state_age_ms_max']:.0f} ms); re-anchored {r['reanchors']} times (max "
               f"|q - q_desired| {r['tracking_error_rad_max']:.4f} rad); {r['skipped_ticks']} ticks found their "
               f"period sent")
    b = r["bridge"]
    out.append(f"  sim_bridge (JTC): {b.get('received', 0)} trajectories received, {b.get('rejected', 0)} rejected"
               + (f" (last: {b['last_rejection']})" if b.get("rejected") else "")
               + f", {b.get('replaced', 0)} replaced, {b.get('timeouts', 0)} command timeouts, real-time lag "
                 f"{b['lag_ms']:.0f} ms; least time a trajectory had left at its receipt "
                 f"{_f(b.get('min_time_left_ms'), '.0f')} ms")
    w = r["windows_10s"]
    out.append("  p95 per 10 s: " + ", ".join(f"{x['p95_ms']:.1f}" for x in w) + " ms; controller step p95 "
               + ", ".join(f"{x['controller_step_ms_p95']:.1f}" for x in w) + " ms")
    c = r["cpu_share"]
    out.append("  CPU [cores]: " + ", ".join(f"{k} {v:.2f}" for k, v in c.items()) + f" of {r['cpu_count']}; load "
               f"average {r['loadavg_before'][0]:.2f} before, {r['loadavg_after'][0]:.2f} after")
    if r.get("machine_shared"):
        out.append(f"  WARNING: other processes took {c.get('other_processes', 0.0):.2f} cores during the run: the "
                   f"periods and steps above are not this controller's alone; rerun on an idle machine for them "
                   f"(the goals and slips stand)")
    return out


def print_report(r: dict[str, Any]) -> None:
    """The bench's figures as text on stdout (``r``: the JSON's content)."""
    print("\n".join(report_lines(r)))
