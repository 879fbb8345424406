"""Which command goes out for which control period when MPC steps may overrun (ROS-free).

Real time splits the controller in two threads. An *output* thread sends exactly one command per
period of a fixed grid, at each period's deadline (its start plus a small margin), whatever the
MPC is doing. The *planner* (the node's main thread) runs one MPC step per period and adds a
*plan* for a target period t: the step's own command for t and the commands its optimizer planned
for t + 1, t + 2, ... (:meth:`ControlLoop.prepare_fallback`), chained from a *base*: the command
the plan continues. The planner picks t and the base so that the step is done before t's deadline
(:meth:`last_sent`, :meth:`continuation`); when a step overruns anyway, the output thread sends
the previous plan's command for the period, so the stream has no gap.

:class:`OutputSchedule` is what both threads share, behind one lock:

* a period gets at most one command, in the order of the periods;
* an entry may go out only if its base is the command that went out last: a plan never
  continues a brake, a different plan or a command that was not sent;
* of the entries that may go out for a period, the newest wins (a newer plan supersedes);
* an entry that needs fresh states (an MPC plan; not a brake) goes out only if ``fresh()`` says
  the robot's states are still arriving.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

C = TypeVar("C")  #: a command (the controller's Tick); compared by identity


@dataclass(frozen=True, slots=True)
class _Entry(Generic[C]):
    cmd: C
    after: Any  #: the loop's target state after the command (what a plan continuing it starts from)
    base: C | None  #: the command it continues (None: the first command of the stream)
    planned: bool  #: a step's plan for later periods, not the step's own command
    needs_fresh: bool  #: send only while the states are fresh (MPC commands; brakes go out regardless)


@dataclass(frozen=True, slots=True)
class Sent(Generic[C]):
    """A command that went out."""

    slot: int  #: its period
    cmd: C
    planned: bool  #: sent from a plan (the step for the period overran or was not made)
    t: float  #: [s] when it was handed to ``send``, by the schedule's clock


class OutputSchedule(Generic[C]):
    """Per-period command bookkeeping of the planner and the output thread (module docstring)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._lock = threading.Lock()
        self.sent_slot = -1  #: the last period something was sent for (read unlocked only as a hint)
        self._last: C | None = None  #: what went out last
        self._last_after: Any = None
        self._plans: dict[int, list[_Entry[C]]] = {}  #: slot -> entries, oldest first
        self._log: list[Sent[C]] = []  #: sent since the last take_sent

    def last_sent(self) -> tuple[int, C | None, Any]:
        """(period, command, target state after it) of what went out last; (-1, None, None) at first."""
        with self._lock:
            return self.sent_slot, self._last, self._last_after

    def continuation(self, slot: int) -> tuple[C, Any] | None:
        """The command (and the state after it) that goes out for ``slot`` unless a newer plan comes:
        the newest entry for ``slot`` that continues what went out last; None if there is none."""
        with self._lock:
            e = self._sendable(slot)
            return None if e is None else (e.cmd, e.after)

    def add_plan(self, first_slot: int, plan: Sequence[tuple[C, Any]], base: C | None,
                 needs_fresh: bool = True) -> None:
        """Commands for ``first_slot``, ``first_slot`` + 1, ... with the state after each: the first
        continues ``base`` (the step's own command), each next one the one before (planned). Entries
        for periods already sent are dropped."""
        with self._lock:
            prev = base
            for i, (cmd, after) in enumerate(plan):
                slot = first_slot + i
                if slot > self.sent_slot:
                    self._plans.setdefault(slot, []).append(_Entry(cmd, after, prev, i > 0, needs_fresh))
                prev = cmd

    def send_due(self, slot: int, send: Callable[[C], None], fresh: Callable[[], bool]) -> C | None:
        """Send the newest entry for ``slot`` that continues what went out last, unless something
        went out for ``slot`` already or it needs fresh states and ``fresh()`` is False; returns the
        command sent, or None. ``send`` runs under the lock, so commands go out in period order."""
        with self._lock:
            if slot <= self.sent_slot:
                return None
            e = self._sendable(slot)
            if e is None or (e.needs_fresh and not fresh()):
                return None
            t = self._clock()
            send(e.cmd)
            self.sent_slot, self._last, self._last_after = slot, e.cmd, e.after
            self._log.append(Sent(slot, e.cmd, e.planned, t))
            for k in [k for k in self._plans if k <= slot]:
                del self._plans[k]
            return e.cmd

    def take_sent(self) -> list[Sent[C]]:
        """What went out since the last call, in order (the planner's bookkeeping)."""
        with self._lock:
            out, self._log = self._log, []
            return out

    def clear_plans(self) -> None:
        with self._lock:
            self._plans.clear()

    def _sendable(self, slot: int) -> _Entry[C] | None:
        for e in reversed(self._plans.get(slot, ())):
            if e.base is self._last:
                return e
        return None
