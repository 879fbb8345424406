"""The real-time controller's per-period command bookkeeping, without ROS or threads."""

from __future__ import annotations

from cvmpc_ros.control.output_schedule import OutputSchedule


class Cmd:
    """A command stands for itself (the schedule compares by identity)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return self.name


def test_one_command_per_period_and_plans_continue_only_what_went_out() -> None:
    sent: list[Cmd] = []
    s: OutputSchedule[Cmd] = OutputSchedule()
    c0, c1 = Cmd("c0"), Cmd("c1")
    assert s.claim(0, c0, sent.append)
    assert not s.claim(0, Cmd("again"), sent.append)  # one per period
    # the step for period 1 planned 2 and 3 after c1; c1 goes out on time: no fallback is due
    f2, f3 = Cmd("f2"), Cmd("f3")
    assert s.claim(1, c1, sent.append)
    s.add_plan(2, [(f2, "after f2"), (f3, "after f3")], base=c1)
    # the step for period 2 overruns: at 2's deadline the plan continues c1, then itself
    assert s.due_fallback(2, sent.append) is f2
    assert s.due_fallback(3, sent.append) is f3
    assert s.due_fallback(4, sent.append) is None  # the plan ends
    assert s.take_covered() == (3, f3, "after f3") and s.take_covered() is None
    assert not s.claim(3, Cmd("late"), sent.append)  # the late step's command for 3 is undone
    assert [c.name for c in sent] == ["c0", "c1", "f2", "f3"] and s.fallbacks_sent == 2


def test_a_plan_never_continues_another_command() -> None:
    sent: list[Cmd] = []
    s: OutputSchedule[Cmd] = OutputSchedule()
    planned_from, brake = Cmd("pending"), Cmd("brake")
    s.add_plan(2, [(Cmd("f2"), None)], base=planned_from)
    assert s.claim(1, brake, sent.append)  # the pending command was undone: a brake went out instead
    assert s.due_fallback(2, sent.append) is None
    assert s.due_fallback(5, sent.append) is None  # not the next period
    # plans for periods already sent are dropped when new ones come
    s.add_plan(3, [(Cmd("f3"), None)], base=brake)
    assert s.claim(2, Cmd("c2"), sent.append)
    assert s.due_fallback(3, sent.append) is None  # f3 continues the brake, but c2 went out for 2
    s.clear_plans()
    assert [c.name for c in sent] == ["brake", "c2"]
