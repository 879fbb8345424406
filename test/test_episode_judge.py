"""The one episode judge (cvmpc_ros/evaluation/metrics.py): its boundaries (exactly at a tolerance,
slip at the limit, a streak broken and restarted, the failures' precedence); the places that judge
(the evaluation's GoalJudge, the demonstrator's monitor, a bag's summary) give the same verdict and
time for the same periods; and the list of every module that uses it, with no other module holding
a threshold of its own (an AST walk of the package)."""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from cvmpc_ros.evaluation.metrics import (
    FALLEN,
    GOAL_TOLERANCE,
    REACHED,
    REST_TOLERANCE,
    SLIP,
    SLIP_LIMIT,
    TIPPED,
    Settling,
    at_goal_at_rest,
    failure_of,
    succeeded,
)

ROOT = Path(__file__).resolve().parents[1]
ABOVE = math.nextafter(SLIP_LIMIT, 1.0)  #: the smallest slip over the limit
BELOW_G = math.nextafter(GOAL_TOLERANCE, 0.0)
BELOW_R = math.nextafter(REST_TOLERANCE, 0.0)


# ---------------------------------------------------------------- the judge itself
def test_thresholds_are_the_papers() -> None:
    assert (GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT) == (0.02, 0.02, 0.02)


def test_at_goal_at_rest_is_strict_at_both_tolerances() -> None:
    assert at_goal_at_rest(BELOW_G, BELOW_R)
    assert not at_goal_at_rest(GOAL_TOLERANCE, 0.0)  # exactly at the goal tolerance: outside
    assert not at_goal_at_rest(0.0, REST_TOLERANCE)  # exactly at the rest tolerance: moving
    assert not at_goal_at_rest(math.nan, 0.0) and not at_goal_at_rest(0.0, math.nan)
    assert at_goal_at_rest(0.029, 0.0, goal_tolerance=0.03) and not at_goal_at_rest(0.0, 0.01, rest_tolerance=0.01)


def test_failure_precedence_and_the_slip_limit() -> None:
    assert failure_of(ABOVE, tipped=True, fallen=True) == FALLEN == "fallen"
    assert failure_of(ABOVE, tipped=True) == TIPPED == "tipped"
    assert failure_of(0.0, tipped=True) == TIPPED and failure_of(0.0, fallen=True) == FALLEN
    assert failure_of(ABOVE) == SLIP == "slip"
    assert failure_of(SLIP_LIMIT) == ""  # exactly at the limit: no failure ...
    assert not succeeded(True, SLIP_LIMIT)  # ... but no success either
    assert succeeded(True, math.nextafter(SLIP_LIMIT, 0.0)) and not succeeded(False, 0.0)
    assert failure_of(math.nan) == ""  # no reading (a bag's pose without an object pose)
    assert failure_of(0.015, slip_limit=0.01) == SLIP


def test_streak_needs_settle_steps_periods_and_restarts_after_a_break() -> None:
    s = Settling(settle_steps=3)
    assert not s.update(0.01, 0.0, 1.0) and not s.update(0.01, 0.0, 1.1)  # two periods: not yet
    assert (s.at_rest, s.reached_at) == (2, 1.0)
    assert not s.update(GOAL_TOLERANCE, 0.0, 1.2)  # exactly at the tolerance breaks it
    assert (s.at_rest, s.reached_at) == (0, None)
    assert not s.update(0.0, BELOW_R, 1.3) and not s.update(0.0, 0.0, 1.4)
    assert not s.update(0.0, REST_TOLERANCE, 1.5)  # moving at exactly the rest tolerance breaks it
    assert [s.update(0.0, 0.0, t) for t in (1.6, 1.7, 1.8)] == [False, False, True]
    assert (s.at_rest, s.reached_at) == (3, 1.6)  # the time of the new streak's first period
    one = Settling(settle_steps=1)
    assert one.update(0.0, 0.0, 2.0) and one.reached_at == 2.0


def test_judge_puts_the_failure_before_the_streak() -> None:
    s = Settling(settle_steps=2)
    assert s.judge(0.0, 0.0, 0.0, slip=0.0) == ""
    assert s.judge(0.0, 0.0, 0.1, slip=ABOVE) == SLIP  # at rest at the goal, but slipped
    assert s.at_rest == 1  # a failed period leaves the streak as it was
    assert s.judge(0.0, 0.0, 0.2, slip=0.0, tipped=True, fallen=True) == FALLEN
    assert s.judge(0.0, 0.0, 0.3, slip=SLIP_LIMIT) == REACHED and s.reached_at == 0.0


# ---------------------------------------------------------------- the places judge alike
#: (dist [m], ||[v; w]||, slip [m]) per period: moving in, a streak broken by a period exactly at the
#: rest tolerance, then one broken by a period exactly at the goal tolerance, then 5 at rest (the
#: last two at exactly the slip limit, which does not fail)
PERIODS = ([(0.2, 0.3, 0.0), (0.05, 0.1, 0.001)] + [(0.01, 0.001, 0.002)] * 3 + [(0.01, REST_TOLERANCE, 0.002)]
           + [(BELOW_G, BELOW_R, 0.003)] * 4 + [(GOAL_TOLERANCE, 0.0, 0.003)]
           + [(0.0, 0.0, 0.004)] * 3 + [(0.0, 0.0, SLIP_LIMIT)] * 2)
DT = 0.02


def _goal_judge(periods: list[tuple[float, float, float]], fallen_at: int = -1) -> tuple[str, float | None, bool]:
    """GoalJudge (cvmpc eval) fed the periods through a stand-in kinematics: (failure, time, success)."""
    from cvmpc_ros.evaluation.episode import GoalJudge

    goal = np.array([0.5, 0.0, 0.4])
    box: dict[str, tuple[float, float]] = {}

    def kin(q: torch.Tensor, dq: torch.Tensor, ddq: torch.Tensor) -> SimpleNamespace:
        d, sp = box["now"]
        return SimpleNamespace(p=torch.tensor(goal + np.array([d, 0.0, 0.0])), v=torch.tensor([sp, 0.0, 0.0]),
                               w=torch.zeros(3), R=torch.eye(3, dtype=torch.float64))

    j = GoalJudge(goal, settle_steps=5)
    z = np.zeros(7)
    for k, (d, sp, slip) in enumerate(periods):
        box["now"] = (d, sp)
        res = SimpleNamespace(q=z, dq=z, ddq_cmd=z, time=DT * (k + 1), fallen=k == fallen_at, tipped=False)
        if j.observe(kin, res, None, slip):  # type: ignore[arg-type]
            break
    r = j.result(time_limit=8.0)
    return r.failure, r.time_s if r.reached else None, r.success


def _monitor(periods: list[tuple[float, float, float]]) -> tuple[str, float | None]:
    """The demonstrator's EpisodeMonitor fed the same periods (measured tray states and slip readings),
    the first state at t = 0 (its time origin) with no judgement of its own."""
    from cvmpc_ros.demos.monitor import EpisodeMonitor

    goal = np.array([0.5, 0.0, 0.4])
    m = EpisodeMonitor(goal, time_limit=8.0, settle_steps=5)
    m.on_slip(0.0)
    m.on_tray_state(0.0, goal + np.array([1.0, 0.0, 0.0]), 1.0)
    for k, (d, sp, slip) in enumerate(periods):
        m.on_slip(slip)
        m.on_tray_state(DT * (k + 1), goal + np.array([d, 0.0, 0.0]), sp)
        if m.outcome:
            break
    return m.outcome, m.time_s if m.outcome == REACHED else None


def test_goal_judge_and_monitor_agree_period_by_period() -> None:
    failure, time_s, success = _goal_judge(PERIODS)
    n = len(PERIODS)
    assert failure == "" and not success  # reached, with the slip exactly at the limit: no success
    assert time_s == pytest.approx(DT * (n - 4), abs=1e-12)  # the first of the last 5 periods
    outcome, t_mon = _monitor(PERIODS)
    assert outcome == REACHED and t_mon == pytest.approx(time_s, abs=1e-12)
    # a slip just over the limit in the streak's last period fails both
    slipped = [*PERIODS[:-1], (0.0, 0.0, ABOVE)]
    assert _goal_judge(slipped)[0] == SLIP and _monitor(slipped) == (SLIP, None)
    # a fall comes before the slip of the same period
    assert _goal_judge(slipped, fallen_at=n - 1)[0] == FALLEN
    # one period short of the streak: nothing decided
    assert _goal_judge(PERIODS[:-1])[0] == "timeout" and _monitor(PERIODS[:-1]) == ("", None)


def test_loop_config_uses_the_judges_tolerances() -> None:
    from cvmpc_ros.control.loop import LoopConfig
    from cvmpc_ros.demos.monitor import EpisodeMonitor
    from cvmpc_ros.demos.sequencer import DemonstratorConfig

    assert (LoopConfig().goal_tolerance, LoopConfig().rest_tolerance) == (GOAL_TOLERANCE, REST_TOLERANCE)
    d = DemonstratorConfig()
    assert (d.goal_tolerance, d.rest_tolerance, d.slip_limit) == (GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT)
    m = EpisodeMonitor(np.zeros(3))
    assert (m.goal_tolerance, m.rest_tolerance, m.slip_limit) == (GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT)


def test_shipped_demonstrator_parameters_are_the_judges() -> None:
    import yaml

    from cvmpc_ros.paths import config_dir

    p = yaml.safe_load((config_dir() / "demonstrator.yaml").read_text())["demonstrator"]["ros__parameters"]
    assert (p["goal_tolerance"], p["rest_tolerance"], p["slip_limit"]) == (GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT)


# ---------------------------------------------------------------- who uses it
JUDGE = "cvmpc_ros.evaluation.metrics"
#: the judge's names (thresholds, functions, the streak, its verdicts)
JUDGE_NAMES = {"GOAL_TOLERANCE", "REST_TOLERANCE", "SLIP_LIMIT", "at_goal_at_rest", "failure_of", "succeeded",
               "Settling", "REACHED", "SLIP", "FALLEN", "TIPPED"}
#: every module that uses the judge, and what it feeds it
USERS = {
    "cvmpc_ros/evaluation/episode.py": "GoalJudge: the simulated tray at each control period's end (cvmpc eval, "
                                       "and through it evaluation/sequence.py's goal sequences)",
    "cvmpc_ros/evaluation/realtime.py": "GoalWatch: the tray of the measured joint states, one per control period "
                                        "(bench-realtime)",
    "cvmpc_ros/demos/monitor.py": "EpisodeMonitor: ground-truth tray poses and /sim/slip, or measured tray states",
    "cvmpc_ros/demos/sequencer.py": "the demonstrator's parameter defaults",
    "cvmpc_ros/cli/demo.py": "summarize_bag: the bag's /sim/tray_pose and /sim/object_pose, one period per pose",
    "cvmpc_ros/bags/episodes.py": "sim_slip_time: the labeling's ground-truth slip (/sim/slip)",
    "cvmpc_ros/control/loop.py": "the 'reached' status: the commanded tray (newest knot), one period, no streak",
    "cvmpc_ros/evaluation/plots.py": "the limit lines of cvmpc eval's plot (no judgement)",
}
#: an identifier that names a threshold of the judge
THRESHOLD = re.compile(r"(?i)^(goal_?tol\w*|rest_?tol\w*|slip_?(limit|lim|threshold|thresh|tol\w*))$")
#: identifiers whose comparison with a number would be a rule of its own
JUDGED = re.compile(r"(?i)(slip|dist|speed)")


def _sources() -> list[Path]:
    return sorted(p for d in ("cvmpc_ros", "sim_bridge") for p in (ROOT / d).rglob("*.py"))


def _name(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Call) and node.args:  # float(slip)
        return _name(node.args[0])
    if isinstance(node, ast.Subscript):  # slip[i]
        return _name(node.value)
    return ""


def _number(node: ast.AST | None) -> bool:
    if isinstance(node, ast.UnaryOp):
        node = node.operand
    return isinstance(node, ast.Constant) and type(node.value) in (int, float)


def _judge_imports(tree: ast.AST) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == JUDGE:
            out |= {a.name for a in node.names} & JUDGE_NAMES
        elif isinstance(node, ast.ImportFrom) and node.module == "cvmpc_ros.evaluation":
            out |= {"metrics"} & {a.name for a in node.names}
    return out


def test_every_module_that_judges_uses_the_one_judge() -> None:
    found = {str(p.relative_to(ROOT)) for p in _sources() if _judge_imports(ast.parse(p.read_text()))}
    found.discard("cvmpc_ros/evaluation/metrics.py")
    assert found == set(USERS), f"update USERS (and what each feeds the judge): {sorted(found ^ set(USERS))}"
    # the lockstep goal sequence judges through GoalJudge
    seq = ast.parse((ROOT / "cvmpc_ros/evaluation/sequence.py").read_text())
    assert any(isinstance(n, ast.ImportFrom) and n.module == "cvmpc_ros.evaluation.episode"
               and "GoalJudge" in {a.name for a in n.names} for n in ast.walk(seq))


def _rogue(tree: ast.AST, rel: str) -> list[str]:
    """Thresholds and rules of a module's own: a threshold name assigned, defaulted or passed a number;
    a slip, distance or speed compared with a number other than 0."""
    bad = []
    for node in ast.walk(tree):
        where = f"{rel}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, (ast.Assign, ast.AnnAssign)):  # goal_tolerance: float = 0.02
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if _number(node.value) and any(THRESHOLD.match(_name(t)) for t in targets):
                bad.append(f"{where} assigns a threshold")
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):  # def f(slip_limit=0.02)
            a = node.args
            pos = a.posonlyargs + a.args
            pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults, strict=True))
            pairs += [(x, d) for x, d in zip(a.kwonlyargs, a.kw_defaults, strict=True) if d is not None]
            for arg, default in pairs:
                if _number(default) and (THRESHOLD.match(arg.arg) or "slip" in node.name.lower()):
                    bad.append(f"{where} {node.name}({arg.arg}=...) defaults a threshold")
        elif isinstance(node, ast.keyword):  # LoopConfig(goal_tolerance=0.02)
            if node.arg and THRESHOLD.match(node.arg) and _number(node.value):
                bad.append(f"{where} passes {node.arg}= a number")
        elif isinstance(node, ast.Compare):  # slip > 0.02, dist < 0.02
            operands = [node.left, *node.comparators]
            if any(_number(x) and not (isinstance(x, ast.Constant) and x.value == 0) for x in operands) \
                    and any(JUDGED.search(_name(x)) for x in operands):
                bad.append(f"{where} compares {', '.join(_name(x) for x in operands if _name(x))} with a number")
    return bad


def test_no_module_has_a_threshold_or_rule_of_its_own() -> None:
    bad = []
    for p in _sources():
        rel = str(p.relative_to(ROOT))
        if rel != "cvmpc_ros/evaluation/metrics.py":
            bad += _rogue(ast.parse(p.read_text()), rel)
    assert not bad, "\n".join(bad)


def test_the_walk_finds_a_threshold_of_its_own() -> None:
    """The walk above is not blind: each kind of rogue threshold in a sample is found, and the
    judge's own module (skipped above) has its thresholds."""
    sample = [
        "SLIP_LIMIT = 0.02",
        "class C:\n    goal_tolerance: float = 0.03",
        "def sim_slip_time(c, limit=0.02): ...",
        "def f(c, *, rest_tol=0.1): ...",
        "LoopConfig(rest_tolerance=0.05)",
        "if float(slip[i]) > 0.02: pass",
        "if self.dist < 0.02 and speed < 0.02: pass",
        "ok = slip > 0.0 and dist < GOAL_TOLERANCE",
    ]
    found = [len(_rogue(ast.parse(src), "x")) for src in sample]
    assert found == [1, 1, 1, 1, 1, 1, 2, 0]
    assert len(_rogue(ast.parse((ROOT / "cvmpc_ros/evaluation/metrics.py").read_text()), "metrics")) >= 3
