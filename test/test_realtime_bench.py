"""``cvmpc bench-realtime``'s ROS-free logic (:mod:`cvmpc_ros.evaluation.realtime`,
:mod:`cvmpc_ros.evaluation.realtime_report`) on a fake clock: the options and the node commands
(``--robot`` reaches both nodes), the goal bookkeeping (reached only with the controller's 'reached'
*and* the tray settled; halted; timed out; slips), the command periods and counters of the measured
window, and the report. The DDS run itself takes minutes (``cvmpc bench-realtime``); the same
watch judges goals over DDS in test_controller_realtime."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cvmpc_ros.errors import InputError
from cvmpc_ros.evaluation.realtime import BenchConfig, BenchLog, cpu_split, node_commands
from cvmpc_ros.evaluation.realtime_report import (
    SHARED_CPU_CORES,
    build_result,
    goal_entries,
    goal_line,
    header_line,
    machine_shared,
    report_lines,
)
from cvmpc_ros.robot.model import build_robot_model

PERIOD = 0.02  # [s]


def _args(*argv: str) -> argparse.Namespace:
    from cvmpc_ros.cli.main import build_parser

    return build_parser().parse_args(["bench-realtime", *argv])


def test_help_documents_robot(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ei:
        _args("--help")
    assert ei.value.code == 0
    out = capsys.readouterr().out
    assert "--robot ROBOT" in out and "fr3" in out and "default panda" in out


def test_options_and_node_commands_carry_the_robot_profile() -> None:
    cfg = BenchConfig.from_args(_args("--robot", "fr3", "--relay", "--domain", "7"), pid=123)
    assert (cfg.robot, cfg.domain, cfg.relay, cfg.lockstep, cfg.command_topic) == ("fr3", 7, True, True,
                                                                                  "joint_command_in")
    cmds = node_commands(cfg, Path("/cfg"), "computed_torque", lambda name: [name])
    assert list(cmds) == ["sim_bridge", "command_relay", "controller"], "start order"
    for name in ("sim_bridge", "controller"):
        assert "robot:=fr3" in cmds[name], name
    assert cmds["controller"][-2:] == ["-r", "joint_command:=joint_command_in"]
    assert "max_delay:=0.008" in cmds["command_relay"] and "drop_every:=5" in cmds["command_relay"]
    assert "--params-file" in cmds["sim_bridge"] and "/cfg/sim_bridge.yaml" in cmds["sim_bridge"]
    plain = BenchConfig.from_args(_args(), pid=123)
    assert (plain.robot, plain.domain) == ("panda", 150 + 123 % 50)
    pc = node_commands(plain, Path("/cfg"), "franka_pid", lambda name: [name])
    assert list(pc) == ["sim_bridge", "controller"] and "robot:=panda" in pc["controller"]
    assert "tracking:=franka_pid" in pc["sim_bridge"] and "-r" not in pc["controller"]
    # the step budget: the params file's unless given (the bench fills it in before it starts the nodes)
    assert plain.step_budget is None and not any("step_budget" in a for a in pc["controller"])
    off = BenchConfig.from_args(_args("--step-budget", "0"), pid=123)
    assert off.step_budget == 0.0
    assert "step_budget:=0.0" in node_commands(off, Path("/cfg"), "computed_torque", lambda name: [name])["controller"]


@pytest.mark.parametrize(("kw", "what"), [({"goals": 0}, "--goals"), ({"goal_timeout": 0.0}, "--goal-timeout"),
                                          ({"relay": True, "relay_delay": -1.0}, "--relay-delay"),
                                          ({"domain": 233}, "--domain"), ({"step_budget": -0.001}, "--step-budget")])
def test_bad_options_are_input_errors(kw: dict[str, Any], what: str) -> None:
    with pytest.raises(InputError, match=what):
        BenchConfig(**kw)


def test_cpu_split_gives_the_controller_the_last_cpu() -> None:
    assert cpu_split([0, 1, 2], "auto") == (True, {2}, {0, 1})
    assert cpu_split([0], "auto") == (False, {0}, {0})
    assert cpu_split([0, 1], "off") == (False, {0, 1}, {0, 1})


@pytest.fixture(scope="module")
def panda() -> Any:
    return build_robot_model("panda")


def _ready_log(panda: Any, relay: bool = False) -> tuple[BenchLog, np.ndarray, np.ndarray]:
    """A log that saw the start-up: 25 commands (and 10 relayed), a state, the object, the bridge."""
    log = BenchLog(relay=relay)
    q = panda.config.home_q("center")
    assert not log.ready()
    for k in range(25):
        log.on_command("controller", 1.0 + PERIOD * k)
    log.on_joint_state(1.0, q, np.zeros(7))
    log.on_object_pose(1.0, np.zeros(3))
    assert not log.ready(), "the bridge's diagnostics are missing"
    log.on_diagnostics("sim_bridge", {"received": "3", "rejected": "0", "lag_ms": "0"}, 1.4)
    if relay:
        assert not log.ready()
        for k in range(10):
            log.on_command("bridge", 1.0 + PERIOD * k)
    assert log.ready()
    tray = panda.tray_state(q, np.zeros(7), np.zeros(7))["p"]
    return log, q, tray


def test_a_goal_is_reached_when_the_controller_says_so_and_the_tray_settled(panda: Any) -> None:
    log, q, tray = _ready_log(panda)
    log.start(10.0)
    run = log.start_goal(tray + 1e-5, panda, now=10.0, settle_steps=5)  # the tray is already there, at rest
    assert run.goal == [round(float(x), 4) for x in tray + 1e-5]
    goal_diag = {"status": "reached", "goal": ", ".join(f"{x:.6g}" for x in run.goal)}
    log.on_diagnostics("controller", {**goal_diag, "goal": "0.1, 0.2, 0.3"}, 10.05)  # another goal's
    assert run.status_reached_s is None
    for k in range(1, 5):  # four periods at rest: not yet settled
        log.on_joint_state(1.0 + PERIOD * k, q, np.zeros(7))
    log.on_diagnostics("controller", goal_diag, 10.1)
    assert run.status_reached_s == pytest.approx(0.1) and not log.goal_over(10.1, timeout=10.0)
    log.on_joint_state(1.0 + PERIOD * 4 + 0.002, q, np.zeros(7))  # the same period: not counted
    assert not log.goal_over(10.11, timeout=10.0)
    log.on_joint_state(1.0 + PERIOD * 5, q, np.zeros(7))
    assert log.goal_over(10.2, timeout=10.0) and log.current is None
    assert (run.outcome, run.duration_s) == ("reached", pytest.approx(0.2))
    assert run.time_s == pytest.approx(PERIOD), "from the goal's start to the first period of the streak"
    assert run.statuses == ["reached", "reached"]
    assert "reached in 0.02 s" in goal_line(0, 3, run)


def test_halted_timeout_and_slips(panda: Any) -> None:
    log, _q, tray = _ready_log(panda)
    log.on_slip(5.0, 0.001)
    log.start(10.0)
    run = log.start_goal(tray + np.array([0.1, 0.0, 0.0]), panda, now=10.0)
    assert run.slip0 == run.slip_scalar_max == 0.001
    log.on_slip(10.3, 0.004)
    log.on_object_pose(0.9, np.array([0.05, 0.0, 0.0]))  # before the goal's start: not its slip
    log.on_object_pose(1.3, np.array([0.0, 0.003, 0.0]))
    assert run.watch.slip_max == pytest.approx(0.003) and run.slip_scalar_max == 0.004
    log.on_diagnostics("controller", {"status": "halted-stale-state"}, 10.05)  # sent with the goal: old news
    assert not log.goal_over(10.06, timeout=10.0)
    log.on_diagnostics("controller", {"status": "halted-limit"}, 10.2)
    assert log.goal_over(10.21, timeout=10.0) and run.outcome == "halted-limit" and run.time_s is None
    run2 = log.start_goal(tray, panda, now=11.0)
    log.on_diagnostics("controller", {"status": "moving"}, 11.1)
    assert not log.goal_over(20.9, timeout=10.0)
    q_far = _q + 0.1
    log.on_joint_state(1.5, q_far, np.zeros(7))  # where the arm is when the goal times out
    assert log.goal_over(21.01, timeout=10.0) and run2.outcome == "timeout"
    assert run2.q_start == pytest.approx(list(_q)) and run2.q_end == pytest.approx(list(q_far))
    entry = goal_entries([run2], [])[0]["realtime"]  # in the JSON: the configuration to rerun it from
    assert entry["q_start"] == run2.q_start and entry["q_end"] == run2.q_end
    assert [r.outcome for r in log.runs] == ["halted-limit", "timeout"]
    assert "mm away" in goal_line(1, 2, run2)


def test_periods_windows_and_counters_of_the_measured_window(panda: Any) -> None:
    log, _, _ = _ready_log(panda, relay=True)
    log.on_diagnostics("command_relay", {"received": "20", "forwarded": "16", "dropped": "4", "reordered": "0",
                                         "send_late_ms_p95": "0.1", "send_late_ms_max": "0.3"}, 1.5)
    log.on_diagnostics("controller", {"status": "holding", "step_ms_p95": "99"}, 1.9)  # before: left out
    log.start(2.0)
    rng = np.random.default_rng(0)
    t = 2.0
    for k in range(1250):  # 25 s at 50 Hz, one late message per second
        t += 0.03 if k % 50 == 49 else PERIOD
        rx = int((t - 0.001 + 1000.0) * 1e9)  # received 1 ms earlier, on a system clock 1000 s ahead
        log.on_command("controller", t, rx_ns=rx, system_now=t + 1000.0)
        if k % 5:
            log.on_command("bridge", t + rng.uniform(0.0, 0.008))
    for s in range(25):
        log.on_diagnostics("controller", {"status": "moving", "step_ms_p95": f"{10 + s}", "steps": f"{50 * s}",
                                          "short_steps": f"{s}"}, 2.5 + s)
    log.on_diagnostics("sim_bridge", {"received": "1003", "rejected": "1", "last_rejection": "x", "lag_ms": "2",
                                      "min_time_left_ms": "38"}, 27.0)
    log.on_diagnostics("command_relay", {"received": "1270", "forwarded": "1016", "dropped": "254",
                                         "reordered": "0", "send_late_ms_p95": "0.2", "send_late_ms_max": "0.9"}, 27.1)
    per = log.periods(t - 2.0)
    p = per["periods"]
    assert p["n_periods"] == 1249 and p["median_ms"] == pytest.approx(20.0)
    assert p["max_ms"] == pytest.approx(30.0) and p["share_over_limit"] == pytest.approx(25 / 1249)
    assert per["periods_by_callback"]["n_periods"] == 1249
    assert per["periods_after_relay"]["n_periods"] == 999
    assert [w["from_s"] for w in per["windows_10s"]] == [0.0, 10.0, 20.0]
    assert [w["controller_step_ms_p95"] for w in per["windows_10s"]] == [19.0, 29.0, 34.0]
    assert log.bridge_figures() == {"received": 1000, "rejected": 1, "replaced": 0, "timeouts": 0, "lag_ms": 2.0,
                                    "last_rejection": "x", "min_time_left_ms": 38.0}
    cfg = BenchConfig(relay=True, step_budget=0.016)
    relay = log.relay_figures(cfg)
    assert (relay["received"], relay["forwarded"], relay["dropped"], relay["max_delay_ms"]) == (1250, 1000, 250, 8.0)
    assert BenchLog().relay_figures(BenchConfig()) == {}
    c_diag = log.controller_diags()
    assert len(c_diag) == 25

    result = build_result(cfg, tracking="computed_torque", start="center", wall=t - 2.0, goals=goal_entries([], []),
                          lockstep=False, periods=per, c_diag=c_diag, t0=log.t0, slips=[(1.0, 0.002)],
                          bridge=log.bridge_figures(), relay=relay,
                          machine={"cpu_share": {"controller": 0.9}, "cpu_count": 2, "loadavg_before": [1.0, 0, 0],
                                   "loadavg_after": [1.5, 0, 0]}, pinning="off")
    assert result["robot"] == "panda" and result["reached_lockstep"] is None
    assert result["controller_step_ms_p95_max"] == 34.0 and result["status_changes"] == [(0.5, "moving", "")]
    text = "\n".join(report_lines(result))
    assert "[OK: target p95 <= 22 ms]" in text and "1 rejected (last: x)" in text and "250 dropped" in text
    assert "left at its receipt 38 ms" in text and "step budget 16 ms: 24 of 1200 steps ran fewer" in text
    assert (result["steps"], result["short_steps"], result["step_budget_s"]) == (1200, 24, 0.016)
    assert "largest slip since the reset 2.00 mm" in text and "lockstep" not in text.split("\n")[1]
    assert "on panda" in header_line(cfg) and "command_relay" in header_line(cfg)
    assert result["machine_shared"] is False and "WARNING" not in text
    shared = {**result, "cpu_share": {"controller": 0.9, "other_processes": 0.4}}
    shared["machine_shared"] = machine_shared(shared["cpu_share"])
    assert shared["machine_shared"] is True
    assert "WARNING: other processes took 0.40 cores" in "\n".join(report_lines(shared))
    assert not machine_shared({"other_processes": SHARED_CPU_CORES - 0.01})


def test_goal_entries_set_real_time_beside_lockstep(panda: Any) -> None:
    from cvmpc_ros.evaluation.metrics import EpisodeResult

    log, q, tray = _ready_log(panda)
    log.start(10.0)
    run = log.start_goal(tray, panda, now=10.0, settle_steps=1)
    log.on_diagnostics("controller", {"status": "reached", "goal": ", ".join(f"{x:.6g}" for x in run.goal)}, 10.01)
    log.on_object_pose(1.1, np.array([0.004, 0.0, 0.0]))
    log.on_joint_state(1.0 + 3 * PERIOD, q, np.zeros(7))
    assert log.goal_over(10.1, timeout=10.0) and run.time_s == pytest.approx(3 * PERIOD)
    ls = EpisodeResult(goal=run.goal, success=True, reached=True, slip_m=0.003, time_s=0.05, alpha_max_deg=1.0,
                       v_max=0.1, omega_max=0.1)
    (entry,) = goal_entries(log.runs, [ls])
    assert entry["realtime"]["reached"] and entry["realtime"]["slip_mm"] == pytest.approx(4.0)
    assert entry["difference"]["slip_mm"] == pytest.approx(1.0)
    assert entry["difference"]["time_s"] == pytest.approx(0.01)
    assert entry["lockstep"]["slip_mm"] == pytest.approx(3.0)
    timed_out = EpisodeResult(goal=run.goal, success=False, reached=False, slip_m=0.0, time_s=10.0,
                              alpha_max_deg=0.0, v_max=0.0, omega_max=0.0, failure="timeout")
    assert goal_entries(log.runs, [timed_out])[0]["difference"]["time_s"] is None
