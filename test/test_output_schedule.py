"""The real-time controller's per-period command bookkeeping, without ROS or threads."""

from __future__ import annotations

import itertools

from cvmpc_ros.control.output_schedule import OutputSchedule


class Cmd:
    """A command stands for itself (the schedule compares by identity)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return self.name


def _fresh() -> bool:
    return True


def _stale() -> bool:
    return False


def _schedule() -> OutputSchedule[Cmd]:
    ticks = itertools.count()
    return OutputSchedule(clock=lambda: float(next(ticks)))


def test_one_command_per_period_and_a_plan_covers_an_overrun() -> None:
    sent: list[Cmd] = []
    s = _schedule()
    c1, c2, f3, f4 = Cmd("c1"), Cmd("c2"), Cmd("f3"), Cmd("f4")
    assert s.last_sent() == (-1, None, None)
    s.add_plan(1, [(c1, "after c1")], base=None)
    assert s.send_due(1, sent.append, _fresh) is c1
    assert s.send_due(1, sent.append, _fresh) is None  # one per period
    assert s.last_sent() == (1, c1, "after c1")
    # the step for period 2 planned 3 and 4 after its own command
    s.add_plan(2, [(c2, "after c2"), (f3, "after f3"), (f4, "after f4")], base=c1)
    assert s.continuation(2) == (c2, "after c2")
    assert s.send_due(2, sent.append, _fresh) is c2
    # the step for period 3 overruns: at 3's deadline the plan goes on; its late command is dropped
    assert s.send_due(3, sent.append, _fresh) is f3
    s.add_plan(3, [(Cmd("late c3"), None)], base=c2)
    assert s.continuation(3) is None and s.send_due(3, sent.append, _fresh) is None
    assert s.send_due(4, sent.append, _fresh) is f4
    assert s.send_due(5, sent.append, _fresh) is None  # the plan ends
    log = s.take_sent()
    assert [(x.slot, x.cmd.name, x.planned) for x in log] == [
        (1, "c1", False), (2, "c2", False), (3, "f3", True), (4, "f4", True)]
    assert [x.t for x in log] == sorted(x.t for x in log) and s.take_sent() == []
    assert [c.name for c in sent] == ["c1", "c2", "f3", "f4"]


def test_newest_plan_wins_and_a_plan_never_continues_another_command() -> None:
    sent: list[Cmd] = []
    s = _schedule()
    c1 = Cmd("c1")
    s.add_plan(1, [(c1, None)], base=None)
    s.send_due(1, sent.append, _fresh)
    a2, a3, b2 = Cmd("a2"), Cmd("a3"), Cmd("b2")
    s.add_plan(2, [(a2, "after a2"), (a3, "after a3")], base=c1)
    s.add_plan(2, [(b2, "after b2")], base=c1)  # a newer step for the same period
    assert s.continuation(2) == (b2, "after b2")
    assert s.send_due(2, sent.append, _fresh) is b2
    assert s.send_due(3, sent.append, _fresh) is None  # a3 continues a2, which did not go out
    # after a gap, a command that continues what went out last may still go out
    c4 = Cmd("c4")
    s.add_plan(4, [(c4, None)], base=b2)
    s.add_plan(4, [(Cmd("from a3"), None)], base=a3)
    assert s.send_due(4, sent.append, _fresh) is c4
    # a plan for periods already sent is dropped
    s.add_plan(3, [(Cmd("old"), None), (Cmd("c5"), None)], base=c4)
    assert s.send_due(5, sent.append, _fresh) is None  # c5 continues "old" (period 3 was not sent)
    assert [c.name for c in sent] == ["c1", "b2", "c4"]


def test_plans_need_fresh_states_brakes_do_not() -> None:
    sent: list[Cmd] = []
    s = _schedule()
    c1, m2, brake = Cmd("c1"), Cmd("m2"), Cmd("brake")
    s.add_plan(1, [(c1, None), (m2, None)], base=None)
    assert s.send_due(1, sent.append, _fresh) is c1
    assert s.send_due(2, sent.append, _stale) is None  # the states stopped: the plan is not sent
    s.add_plan(3, [(brake, "braking")], base=c1, needs_fresh=False)
    assert s.send_due(3, sent.append, _stale) is brake
    s.add_plan(4, [(Cmd("c4"), None)], base=brake)
    s.clear_plans()
    assert s.send_due(4, sent.append, _fresh) is None
    assert [c.name for c in sent] == ["c1", "brake"]
