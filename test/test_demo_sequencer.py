"""The demonstrator's ROS-free core on a fake clock: config, monitor, forward-kinematics judge, sequencing.

:class:`FakePort` stands in for the node: every ``spin_until`` iteration is one 20 ms control
period of a fake world whose tray moves towards the last published goal, and whose scripted
operator calls the sequencer's services at given times. The order of the port calls (the
node's service calls and goals) is the sequencing being tested.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from cvmpc_ros.bags.recording import recorded_topics
from cvmpc_ros.demos.monitor import REACHED, SLIP, TIMEOUT, EpisodeMonitor
from cvmpc_ros.demos.sequencer import DemoAbort, DemonstratorConfig, Sequencer
from cvmpc_ros.errors import ConfigError, InputError

DT = 0.02
HOME = np.array([0.5, 0.0, 0.45])
GOAL = np.array([0.45, 0.2, 0.5])


class FakeWorld:
    """A tray that moves a fraction of the way to the goal each period (exactly at rest once close),
    a ground-truth slip that grows from ``slip_from`` [s], and operator actions at wall times."""

    def __init__(self, gain: float = 0.25, slip_from: float | None = None, move: bool = True) -> None:
        self.p = HOME.copy()
        self.goal: np.ndarray | None = None
        self.t = 1.0  # robot clock
        self.gain, self.slip_from, self.move = gain, slip_from, move
        self.slip = 0.0
        self.actions: list[tuple[float, str]] = []  # (wall time, 'placed' | 'mark')
        self.answers: list[tuple[float, str, bool, str]] = []
        self.seq: Sequencer | None = None

    def tick(self, port: FakePort) -> None:
        assert self.seq is not None
        self.t += DT
        v = np.zeros(3)
        if self.goal is not None and self.move:
            step = self.gain * (self.goal - self.p)
            if np.linalg.norm(step) < 1e-4:
                step = self.goal - self.p
            self.p = self.p + step
            v = step / DT
        if self.slip_from is not None and self.t >= self.slip_from:
            self.slip += 0.004
        self.seq.on_joint_state(self.t, np.r_[self.p, np.zeros(4)], np.r_[v, np.zeros(4)])
        self.seq.on_tray(self.t, self.p, np.array([1.0, 0.0, 0.0, 0.0]))
        self.seq.on_slip(self.slip)
        for when, what in list(self.actions):
            if port.t >= when:
                self.actions.remove((when, what))
                ok, msg = self.seq.on_object_placed() if what == "placed" else self.seq.on_mark_slip()
                self.answers.append((port.t, what, ok, msg))


class FakePort:
    """The node as the sequencer sees it; ``t`` is the fake wall clock."""

    def __init__(self, world: FakeWorld) -> None:
        self.t = 0.0
        self.world = world
        self.calls: list[tuple[Any, ...]] = []
        self.logs: list[str] = []

    def monotonic(self) -> float:
        return self.t

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        t_end = self.t + timeout
        while not cond():
            if self.t >= t_end - 1e-9:
                return False
            self.t += DT
            self.world.tick(self)
        return True

    def enable_controller(self, on: bool) -> None:
        self.calls.append(("enable", on))

    def set_metadata(self, fields: dict[str, str]) -> None:
        self.calls.append(("metadata", fields["source"], fields["goal"]))

    def reset_sim(self) -> str:
        self.calls.append(("reset",))
        self.world.p, self.world.slip = HOME.copy(), 0.0
        return "reset"

    def start_episode(self) -> str:
        self.calls.append(("start",))
        return "bag.mcap"

    def stop_episode(self) -> str:
        self.calls.append(("stop",))
        return "bag.mcap (10 messages)"

    def mark_slip(self) -> bool:
        self.calls.append(("mark", round(self.t, 3)))
        return True

    def publish_goal(self, goal: np.ndarray) -> None:
        self.calls.append(("goal", tuple(np.round(goal, 3))))
        self.world.goal = np.asarray(goal, dtype=float)

    def info(self, text: str) -> None:
        self.logs.append(text)

    def warning(self, text: str) -> None:
        self.logs.append("WARNING " + text)


def _judge(t: float, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
    return q[:3], float(np.linalg.norm(dq[:3]))


def _graph(world: FakeWorld, **cfg: Any) -> tuple[Sequencer, FakePort]:
    port = FakePort(world)
    c = DemonstratorConfig(**cfg)
    seq = Sequencer(c, port, _judge if c.source == "operator" else None, HOME if c.source == "operator" else None)
    world.seq = seq
    return seq, port


def _kinds(port: FakePort) -> list[str]:
    return [c[0] for c in port.calls]


# ---------------------------------------------------------------- config
def test_config_checks_and_parameters() -> None:
    for bad, field in (({"source": "robot"}, "source"), ({"episodes": 0}, "episodes"),
                       ({"time_limit": -1.0}, "time_limit"), ({"slip_grace": float("nan")}, "slip_grace"),
                       ({"settle_steps": 0}, "settle_steps")):
        with pytest.raises(ConfigError) as err:
            DemonstratorConfig(**bad)
        assert err.value.field == field
    given = {"source": "operator", "episodes": 3, "home_position": [0.5, 0.1, 0.4], "time_limit": 5.0}
    declared: dict[str, Any] = {}

    def p(name: str, default: Any) -> Any:
        declared[name] = default
        return given.get(name, default)

    c = DemonstratorConfig.from_parameters(p)
    assert c.source == "operator" and c.episodes == 3 and c.home_position == (0.5, 0.1, 0.4) and c.time_limit == 5.0
    assert declared["home_position"] is None and declared["slip_grace"] == 1.0 and declared["robot"] == "panda"
    assert DemonstratorConfig(time_limit=2.0).wall_limit == 50.0
    assert DemonstratorConfig(wall_time_limit=7.0).wall_limit == 7.0


def test_params_files_name_every_parameter() -> None:
    """config/demonstrator.yaml and config/recorder.yaml: the keys the nodes declare, nothing else."""
    import yaml

    from cvmpc_ros.paths import config_dir

    demo = yaml.safe_load((config_dir() / "demonstrator.yaml").read_text())["demonstrator"]["ros__parameters"]
    fields = set(DemonstratorConfig.__dataclass_fields__) - {"home_position"}  # commented out: unset by default
    assert set(demo) == fields | {"reset_service", "recorder", "controller_enable"}
    DemonstratorConfig(**{k: v for k, v in demo.items() if k in fields})  # valid values
    rec = yaml.safe_load((config_dir() / "recorder.yaml").read_text())["recorder"]["ros__parameters"]
    assert rec["source"] == "sim" and recorded_topics(rec["topics"], "operator")[1] == [
        "/sim/tray_pose", "/sim/object_pose", "/sim/slip"]


# ---------------------------------------------------------------- monitor
def test_monitor_measured_speed_and_operator_marks() -> None:
    m = EpisodeMonitor(GOAL, settle_steps=3, time_limit=1.0)
    m.on_tray_state(1.0, GOAL + 0.005, 0.5)  # at the goal, moving
    m.on_tray_state(1.0, GOAL, 0.0)  # not newer: ignored
    assert m.at_rest == 0
    for k in range(1, 4):
        m.on_tray_state(1.0 + DT * k, GOAL, 0.001)
    assert m.outcome == REACHED and m.time_s == pytest.approx(DT)
    assert m.on_mark() and m.outcome == SLIP and m.marked  # a late mark turns it into a slip
    assert not m.on_mark()  # once
    m = EpisodeMonitor(GOAL, time_limit=0.5)
    for k in range(30):
        m.on_tray_state(DT * k, HOME, 0.0)
    assert m.outcome == TIMEOUT
    m.close()
    assert not m.on_mark() and m.outcome == TIMEOUT  # stopped: no more marks
    m = EpisodeMonitor(GOAL)
    m.on_slip(0.5)  # ground truth is not what an operator episode listens to, but it still works
    assert not m.outcome  # (stale: before a reading below the limit)


# ---------------------------------------------------------------- forward kinematics
def test_tray_judge_and_home_position() -> None:
    from cvmpc_ros.demos.operator import TrayJudge, home_position
    from cvmpc_ros.robot.model import build_robot_model

    model = build_robot_model("panda")
    q0 = model.config.home_q("center")
    np.testing.assert_allclose(home_position(model, "center"), [0.5, 0.0, 0.45], atol=1e-4)
    np.testing.assert_allclose(home_position(model, "center", [0.4, 0.1, 0.5]), [0.4, 0.1, 0.5])
    with pytest.raises(ConfigError, match="home_position"):
        home_position(model, "center", [0.4, 0.1])
    with pytest.raises(ConfigError, match="unknown start"):
        home_position(model, "nowhere")
    np.testing.assert_allclose(home_position(build_robot_model("fr3"), "center"), [0.5, 0.0, 0.45], atol=1e-4)
    judge = TrayJudge(model, period=0.02)
    dq = np.zeros(7)
    dq[0] = 0.3  # base joint: the tray turns about z at 0.3 rad/s, 0.5 m out
    p, speed = judge(10.0, q0, dq)
    st = model.tray_state(q0, dq, np.zeros(7))
    np.testing.assert_allclose(p, st["p"])
    r = np.linalg.norm(st["p"][:2])
    assert speed == pytest.approx(np.hypot(0.3 * r, 0.3), rel=1e-6)  # ||[v; w]|| = ||J dq||
    assert judge(10.001, q0, dq) is None and judge(10.019, q0, dq) is None  # 1 kHz states: decimated
    assert judge(10.02, q0, dq) is not None
    assert judge(3.0, q0, np.zeros(7)) == (pytest.approx(st["p"]), 0.0)  # a restarted clock starts over
    with pytest.raises(InputError, match="NaN"):
        judge.tray(np.full(7, np.nan), dq)
    with pytest.raises(ConfigError):
        TrayJudge(model, period=-1.0)


# ---------------------------------------------------------------- sequencing, sim
def test_sim_episodes_reset_mark_ground_truth_slip_and_stop() -> None:
    world = FakeWorld(slip_from=None)
    seq, port = _graph(world, episodes=2, settle_steps=3)
    out = seq.run([GOAL, GOAL + np.array([0.0, -0.3, 0.0])])
    assert out == {REACHED: 2}
    one = ["enable", "metadata", "reset", "start", "enable", "goal", "stop"]
    assert _kinds(port) == one + one, port.calls
    assert port.calls[0] == ("enable", False) and port.calls[1][1] == "sim"
    world = FakeWorld(slip_from=1.2)
    seq, port = _graph(world, episodes=1)
    assert seq.run([GOAL]) == {SLIP: 1}
    assert _kinds(port)[-2:] == ["mark", "stop"]  # the ground-truth slip marked in the bag
    assert seq.on_mark_slip()[0] is False  # sim: marks are the simulator's
    assert any("1/1: slip" in m and "slip marked" in m for m in port.logs)


# ---------------------------------------------------------------- sequencing, operator
def test_operator_episode_homes_waits_for_the_object_and_takes_the_mark() -> None:
    world = FakeWorld(gain=0.1, slip_from=0.0)  # the ground truth slips at once: must be ignored
    seq, port = _graph(world, source="operator", episodes=1, settle_steps=3, slip_grace=0.5)
    world.p = HOME + np.array([0.05, 0.0, 0.0])  # the arm is somewhere else: homing moves it
    world.actions = [(0.1, "placed"), (0.3, "mark"), (2.0, "placed"), (2.5, "mark"), (2.5, "mark")]
    assert seq.run([GOAL]) == {SLIP: 1}
    assert _kinds(port) == ["enable", "goal", "metadata", "start", "goal", "mark", "stop"], port.calls
    assert port.calls[1] == ("goal", tuple(np.round(HOME, 3))) and port.calls[2][1] == "operator"
    assert "reset" not in _kinds(port)  # never the simulator's reset
    (_, _, ok0, msg0), (_, _, ok1, msg1), (_, _, ok2, _), (t3, _, ok3, _), (_, _, ok4, msg4) = world.answers
    assert not ok0 and "not waiting for the object (phase: homing)" in msg0  # the arm is not home yet
    assert not ok1 and "no episode is running" in msg1  # no slip before the episode
    assert ok2 and ok3 and not ok4 and "marked already" in msg4  # a second press is refused
    assert port.calls[-2] == ("mark", pytest.approx(t3))  # forwarded to the recorder at once
    assert any("slip by the operator, slip marked" in m for m in port.logs)
    assert not seq.on_mark_slip()[0] and seq.phase == "done"


def _press_after_reached(late: float) -> tuple[Sequencer, FakePort, FakeWorld, list[float]]:
    """One operator episode whose operator presses ``late`` [s] after the goal was reached."""
    world = FakeWorld(gain=0.5)
    seq, port = _graph(world, source="operator", episodes=1, settle_steps=3, slip_grace=1.0)
    world.actions = [(0.2, "placed")]
    queued: list[float] = []
    tick = world.tick

    def tick_then_press(p: FakePort) -> None:
        tick(p)
        mon = seq.monitor
        if not queued and seq.phase == "running" and mon is not None and mon.outcome == REACHED:
            queued.append(p.t)
            world.actions.append((p.t + late, "mark"))

    world.tick = tick_then_press  # type: ignore[method-assign]
    seq.run([GOAL])
    return seq, port, world, queued


def test_operator_late_mark_within_the_grace_turns_reached_into_slip() -> None:
    seq, port, world, queued = _press_after_reached(0.3)  # within slip_grace (1 s)
    assert seq.monitor is None and _kinds(port)[-2:] == ["mark", "stop"] and queued
    assert world.answers[-1][2] and world.answers[-1][0] == pytest.approx(queued[0] + 0.3)
    assert any("1/1: slip" in m for m in port.logs)
    seq, port, world, queued = _press_after_reached(1.5)  # after it: the episode was stopped as reached
    assert "mark" not in _kinds(port) and queued and world.actions  # the press never reached an episode
    assert any("1/1: reached" in m and "no slip marked" in m for m in port.logs)
    assert not seq.on_mark_slip()[0]


def test_operator_homing_failure_and_place_timeout_abort() -> None:
    world = FakeWorld(move=False)
    world.p = HOME + np.array([0.1, 0.0, 0.0])  # the controller never moves the arm
    seq, _ = _graph(world, source="operator", home_time_limit=0.5)
    with pytest.raises(DemoAbort, match=r"homing to .* failed: timeout"):
        seq.run([GOAL])
    world = FakeWorld()
    seq, port = _graph(world, source="operator", place_timeout=1.0, settle_steps=2)
    with pytest.raises(DemoAbort, match="place_timeout 1 s"):
        seq.run([GOAL])
    assert "start" not in _kinds(port)  # no bag without the object
    with pytest.raises(ConfigError, match="judge"):
        Sequencer(DemonstratorConfig(source="operator"), port)
