"""Which command goes out for which control period, when MPC steps may overrun (ROS-free).

The real-time controller sends one command per period of a fixed timer grid. Its main thread
computes each command one period ahead; when a step overruns, a second thread sends, for the
periods left uncovered, the commands that the previous step planned (:meth:`ControlLoop.
prepare_fallback`). :class:`OutputSchedule` is the bookkeeping both threads share, behind one
lock:

* periods are counted on the timer's grid (``slot``); each gets at most one command;
* a planned command for period j is valid only if what went out for period j - 1 is the command
  it was planned from (its *base*): a plan never continues a brake, an undone command or a
  different plan;
* what the fallback thread sent is handed to the main thread once (:meth:`take_covered`), which
  then continues the loop from it instead of from its own late command.

:meth:`claim` and :meth:`due_fallback` call ``send`` under the lock, so the commands go out in the
order of their periods even when both threads act at once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, Generic, TypeVar

C = TypeVar("C")  #: a command (the controller's Tick); compared by identity


class OutputSchedule(Generic[C]):
    """Per-period command bookkeeping for a main and a fallback thread (see module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.sent_slot = -1  #: the last period something was sent for
        self._last: C | None = None  #: what went out for sent_slot
        self._plans: dict[int, list[tuple[C, Any, C | None]]] = {}  #: slot -> [(command, state, base)]
        self._covered: tuple[int, C, Any] | None = None  #: the newest fallback sent, not yet handed over
        self.fallbacks_sent = 0

    def claim(self, slot: int, cmd: C, send: Callable[[C], None]) -> bool:
        """Main thread: send ``cmd`` for ``slot`` unless the period is covered already (False)."""
        with self._lock:
            if self.sent_slot >= slot:
                return False
            self.sent_slot, self._last = slot, cmd
            send(cmd)
            return True

    def covered(self, slot: int) -> bool:
        """Whether something went out for ``slot`` already."""
        with self._lock:
            return self.sent_slot >= slot

    def add_plan(self, first_slot: int, plan: list[tuple[C, Any]], base: C | None) -> None:
        """The commands planned for ``first_slot``, ``first_slot`` + 1, ...: the first continues
        ``base``, each next one the one before. Plans for periods already sent are dropped."""
        with self._lock:
            prev = base
            for i, (cmd, state) in enumerate(plan):
                self._plans.setdefault(first_slot + i, []).append((cmd, state, prev))
                prev = cmd
            for k in [k for k in self._plans if k <= self.sent_slot]:
                del self._plans[k]

    def due_fallback(self, slot: int, send: Callable[[C], None]) -> C | None:
        """Fallback thread, at ``slot``'s deadline: send the planned command that continues what went
        out for the period before, and return it; None if the period is covered or nothing does."""
        with self._lock:
            if self.sent_slot != slot - 1:
                return None
            for cmd, state, base in self._plans.get(slot, []):
                if base is self._last:
                    self.sent_slot, self._last = slot, cmd
                    self._covered = (slot, cmd, state)
                    self.fallbacks_sent += 1
                    send(cmd)
                    return cmd
            return None

    def take_covered(self) -> tuple[int, C, Any] | None:
        """Main thread: the newest fallback sent since the last call (slot, command, state after it)."""
        with self._lock:
            out, self._covered = self._covered, None
            return out

    def clear_plans(self) -> None:
        with self._lock:
            self._plans.clear()
