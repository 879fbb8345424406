"""The sim_bridge node's ROS-free logic (:mod:`sim_bridge.bridge`) on a fake wall clock with the real
MuJoCo simulator: real-time ticks (how many physics steps, ground truth once per period, /clock every
k-th tick, markers at their rate, the sim clock slowing down when far behind), lockstep periods, the
reset clock grid and messages from before a reset, the pacing loop and the rejection log; the node's
parameter table and what it builds (:mod:`sim_bridge.assembly`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from cvmpc_ros.control.joint_trajectory import JointTrajectory, rolling
from cvmpc_ros.errors import ConfigError
from sim_bridge.bridge import BridgeConfig, BridgeCore, Pacer, RejectionLog, run_paced
from sim_bridge.jtc import TrajectoryRejected
from sim_bridge.simulator import CLOCK_START, Simulator

H = 0.001  # [s] physics step (config/sim.yaml)
PERIOD = 0.02  # [s] control period


@pytest.fixture
def sim() -> Simulator:
    return Simulator("cube")  # a fresh one per test: a core starts at the clock its reset gives


def _core(sim: Simulator, **kw: Any) -> BridgeCore:
    return BridgeCore(sim, BridgeConfig(**kw), wall=50.0)


def _hold(core: BridgeCore, stamp: float, dq1: float = 0.0) -> JointTrajectory:
    """A one-point trajectory 0.1 s after ``stamp``: the current q (joint 1 moved by ``dq1``), at rest."""
    q = core.res.q.copy()
    q[0] += dq1
    return rolling(stamp, 0.1, q[None], np.zeros((1, 7)), np.zeros((1, 7)))


def test_real_time_ticks_step_to_the_wall_clock_and_flag_what_to_publish(sim: Simulator) -> None:
    core = _core(sim)  # 500 Hz states, /clock at 100 Hz (every 5th tick), markers at 10 Hz
    first = core.current()
    assert first.stamp == CLOCK_START and first.truth and first.clock
    assert (core.clock_every, core.marker_every, core.max_catchup) == (5, 100, 100)
    assert core.tick(50.0005) is None, "no step due within the first millisecond"
    pubs = []
    for k in range(1, 101):  # every 2 ms of wall time for 0.2 s
        pub = core.tick(50.0 + 0.002 * k + 1e-9)
        assert pub is not None
        assert pub.stamp == pytest.approx(CLOCK_START + 0.002 * k, abs=1e-9)
        pubs.append(pub)
    assert core.steps() == 200
    assert [i for i, p in enumerate(pubs) if p.truth] == list(range(9, 100, 10)), "truth once per period"
    assert [i for i, p in enumerate(pubs) if p.clock] == list(range(4, 100, 5)), "/clock every 5th tick"
    assert [i for i, p in enumerate(pubs) if p.markers] == [49, 99], "markers every 0.1 s"
    assert core.lag_steps == 0


def test_real_time_far_behind_slows_the_sim_clock_down(sim: Simulator) -> None:
    core = _core(sim)
    pub = core.tick(51.0)  # 1 s late: only max_lag (0.1 s) is simulated, the rest given up
    assert pub is not None and pub.stamp == pytest.approx(CLOCK_START + 0.1, abs=1e-9)
    assert core.lag_steps == 900 and core.diagnostic_values()["lag_ms"] == pytest.approx(900.0)
    assert core.tick(51.0) is None, "caught up with the (shifted) wall clock"
    pub = core.tick(51.002 + 1e-9)
    assert pub is not None and pub.stamp == pytest.approx(CLOCK_START + 0.102, abs=1e-9)


def test_reset_moves_the_clock_on_and_ignores_messages_from_before(sim: Simulator) -> None:
    core = _core(sim)
    assert core.reset(60.0).stamp == CLOCK_START and core.reset_at is None, "no motion: the clock stays"
    assert core.receive(_hold(core, CLOCK_START, 0.01))
    core.tick(60.5)
    old = core.now()
    pub = core.reset(70.0)
    assert pub.stamp == CLOCK_START + 100.0 == core.now() and core.reset_at == CLOCK_START + 100.0
    np.testing.assert_allclose(pub.res.q, sim.panda_cfg.home_q("center"), atol=1e-12)
    assert core.tick(70.0) is None, "real time restarts from the reset's wall time"
    # stamped before the reset: ignored (not rejected, though it ends in the past)
    assert not core.receive(_hold(core, old))
    st = core.jtc.stats
    assert (st.ignored, st.rejected, st.received) == (1, 0, 1)
    assert core.diagnostic_values()["ignored_before_reset"] == 1
    # a stamp-zero one (start on arrival) is taken; a non-finite one is rejected with JTC's reason
    assert core.receive(_hold(core, 0.0))
    bad = _hold(core, 0.0, np.nan)
    with pytest.raises(TrajectoryRejected, match="Non-finite positions"):
        core.receive(bad)
    assert core.diagnostic_values()["last_rejection"] == core.jtc.stats.last_rejection != ""


def test_lockstep_steps_one_period_per_message_and_republishes_while_idle(sim: Simulator) -> None:
    core = _core(sim, sync=True)
    assert core.idle_publication() is not None, "idle until the first valid message"
    assert core.marker_periods == 5
    t0 = core.now()
    target = core.res.q[0] + 0.01
    assert core.receive(_hold(core, t0, 0.01))
    pubs = [core.step_sync() for _ in range(15)]
    assert core.idle_publication() is None
    np.testing.assert_allclose([p.stamp for p in pubs], t0 + PERIOD * np.arange(1, 16), atol=1e-9)
    assert all(p.truth and p.clock for p in pubs)
    assert [i for i, p in enumerate(pubs) if p.markers] == [4, 9, 14]
    assert abs(pubs[-1].res.q[0] - target) < 1e-3, "joint 1 follows the message and holds its end"
    assert core.diagnostic_values()["mode"] == "sync" and "sync (lockstep)" in core.describe()
    core.reset(0.0)
    assert core.idle_publication() is not None and core.now() == CLOCK_START + 100.0


def test_config_rejects_rates_that_are_not_positive() -> None:
    with pytest.raises(ConfigError, match="clock_rate"):
        BridgeConfig(clock_rate=0.0)
    with pytest.raises(ConfigError, match="cmd_timeout"):
        BridgeConfig(cmd_timeout=-1.0)


def test_rejection_log_says_when_a_new_kind_of_rejection_comes() -> None:
    log = RejectionLog()
    late = "Received trajectory with non-zero start time ({:f}) that ends in the past ({:f})"
    assert log.is_new_kind(late.format(0.05, 0.55))
    assert not log.is_new_kind(late.format(12.34, 12.36)), "the same kind, other numbers: throttled"
    assert log.is_new_kind("Non-finite positions at point #0.")
    assert log.is_new_kind(late.format(1.0, 2.0)), "a kind again after another one"


class _FakeClock:
    def __init__(self) -> None:
        self.t = 10.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)
        self.t += dt


def test_pacer_sleeps_to_each_tick_and_restarts_after_a_stall() -> None:
    clk = _FakeClock()
    pacer = Pacer(0.002, clock=clk, sleep=clk.sleep)
    pacer.wait()
    clk.t += 0.0005  # the tick's own work
    pacer.wait()
    assert clk.slept == pytest.approx([0.002, 0.0015]) and clk.t == pytest.approx(10.004)
    clk.t += 0.05  # late, but within restart_after: no sleep, the next ticks catch up
    pacer.wait()
    assert len(clk.slept) == 2 and pacer.next_t == pytest.approx(10.006)
    clk.t += 0.5  # stalled: the pacing restarts from now instead of racing through 250 ticks
    pacer.wait()
    assert pacer.next_t == clk.t
    pacer.wait()
    assert clk.slept[-1] == pytest.approx(0.002)


def test_run_paced_survives_a_failing_tick_but_not_while_stopping() -> None:
    clk = _FakeClock()
    ticks: list[int] = []
    errors: list[Exception] = []
    stopping = [False]

    def tick() -> None:
        ticks.append(len(ticks))
        if len(ticks) == 2:
            raise RuntimeError("boom")
        if len(ticks) == 4:
            stopping[0] = True
            raise RuntimeError("context gone")

    run_paced(Pacer(0.002, clock=clk, sleep=clk.sleep), tick, lambda: stopping[0], errors.append)
    assert len(ticks) == 4 and [str(e) for e in errors] == ["boom"]
    assert clk.t == pytest.approx(10.008)


def test_node_parameters_cover_the_config_with_its_defaults() -> None:
    """Each BridgeConfig field (but the internal max_lag) is a node parameter of the same name and
    default, so a misspelt row cannot silently fall back to the default; config/sim_bridge.yaml lists
    every parameter."""
    from dataclasses import fields

    from cvmpc_ros.paths import config_dir
    from cvmpc_ros.yamlio import load_yaml
    from sim_bridge.assembly import PARAMS

    rows = {r[0]: r for r in PARAMS}
    assert len(rows) == len(PARAMS), "a parameter declared twice"
    for f in fields(BridgeConfig):
        if f.name != "max_lag":
            assert f.name in rows and rows[f.name][1] == f.default, f.name
    yaml = load_yaml(config_dir() / "sim_bridge.yaml")["sim_bridge"]["ros__parameters"]
    assert set(yaml) == set(rows)


def test_build_core_from_the_parameter_values(monkeypatch: pytest.MonkeyPatch) -> None:
    """The node's parameter values (the table's defaults, changed ones) build the core: its config
    fields, the robot profile with the prefix, the tracking mode and object; a bad tracking mode is a
    ConfigError naming the parameter, raised before the simulator is built."""
    from sim_bridge import assembly
    from sim_bridge.assembly import PARAMS, build_core

    values = {r[0]: r[1] for r in PARAMS}
    core = build_core({**values, "arm_prefix": "left_fr3_", "robot": "fr3", "sync": True, "clock_rate": 50.0,
                       "tracking": "franka_pid", "start": "left"}, wall=50.0)
    assert core.cfg == BridgeConfig(start="left", sync=True, clock_rate=50.0)
    assert core.names == [f"left_fr3_joint{i}" for i in range(1, 8)]
    assert core.sim.tracking == "franka_pid" and core.sim.object.name == "cube"

    def no_simulator(*_a: Any, **_k: Any) -> None:
        raise AssertionError("the simulator was built")

    monkeypatch.setattr(assembly, "Simulator", no_simulator)
    with pytest.raises(ConfigError) as e:
        build_core({**values, "tracking": "pd"}, wall=50.0)
    assert e.value.field == "tracking"
