"""The emulated network hop between the controller and the robot, ROS-free (the ``command_relay``
node, :mod:`cvmpc_ros.nodes.relay_node`, only wires it to topics and a sender thread): which
messages go and when (:class:`RelaySchedule`), the messages waiting for their due time and the
counters (:class:`RelayQueue`). Times are arguments (monotonic seconds), so it runs on a fake clock
in the tests; nothing here is thread-safe (the node holds its condition variable around every call).
"""

from __future__ import annotations

import heapq
import random
from collections import deque

from cvmpc_ros.errors import ConfigError

#: [s] a middleware receipt time further back than this is not believed (clocks stepped)
MAX_RECEIPT_AGE = 0.05


class RelaySchedule:
    """Which messages go, and when (ROS-free): the seeded delay of each and the drops.

    Args:
        max_delay: [s] the delays are uniform in [0, max_delay].
        drop_every: every n-th message (1-based) is dropped; 0: none.
        seed: of the delays (message n always gets the n-th draw, dropped or not).
    """

    def __init__(self, max_delay: float, drop_every: int, seed: int):
        if not 0.0 <= max_delay < float("inf"):
            raise ConfigError(f"must be a finite number >= 0, got {max_delay}", field="max_delay")
        if drop_every < 0:
            raise ConfigError(f"must be >= 0 (0: drop none), got {drop_every}", field="drop_every")
        self.max_delay = float(max_delay)
        self.drop_every = int(drop_every)
        self._rng = random.Random(seed)
        self.n = 0  #: messages seen

    def next(self) -> float | None:
        """The delay [s] of the next message, or None: it is dropped."""
        self.n += 1
        delay = self._rng.uniform(0.0, self.max_delay)
        if self.drop_every and self.n % self.drop_every == 0:
            return None
        return delay


def receipt_time(now: float, rx_ns: int, system_now: float) -> float:
    """[s] on the monotonic clock (``now``): when the middleware received a message, from its receipt
    stamp ``rx_ns`` [ns] on the system clock (``system_now`` [s] now; 0: none, then ``now``), at most
    :data:`MAX_RECEIPT_AGE` back. The relay's own executor latency is then no part of the delay."""
    if rx_ns <= 0:
        return now
    return min(now, max(now - MAX_RECEIPT_AGE, now - (system_now - rx_ns * 1e-9)))


class RelayQueue:
    """The messages waiting for their due time (receipt + delay), earliest first, and the counters.
    A message is never held back for an earlier one: with delays that differ by more than the spacing
    of the messages, they leave in another order than they came (counted in ``reordered``).

    Args:
        schedule: the delays and drops.
        late_window: how many of the last send latenesses the percentiles are over.
    """

    def __init__(self, schedule: RelaySchedule, late_window: int = 500):
        self.schedule = schedule
        self._heap: list[tuple[float, int, bytes]] = []  #: (due time [s], seq, message)
        self.received = self.forwarded = self.dropped = self.reordered = 0
        self._last_sent_seq = -1
        self.late_ms: deque[float] = deque(maxlen=late_window)  #: how late after its due time each message left

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, data: bytes, t_rx: float) -> bool:
        """A message received at ``t_rx`` [s]: queued at its due time (True) or dropped (False)."""
        seq = self.received
        self.received += 1
        delay = self.schedule.next()
        if delay is None:
            self.dropped += 1
            return False
        heapq.heappush(self._heap, (t_rx + delay, seq, bytes(data)))
        return True

    def next_due(self) -> float | None:
        """[s] the earliest due time (None: nothing waits)."""
        return self._heap[0][0] if self._heap else None

    def pop(self) -> tuple[float, int, bytes]:
        """The earliest message: (due time [s], sequence number, message)."""
        return heapq.heappop(self._heap)

    def sent(self, due: float, seq: int, now: float) -> None:
        """Message ``seq`` (due at ``due``) left at ``now`` [s]."""
        self.forwarded += 1
        self.late_ms.append((now - due) * 1e3)
        if seq < self._last_sent_seq:
            self.reordered += 1
        self._last_sent_seq = max(self._last_sent_seq, seq)

    def diagnostic_values(self) -> dict[str, object]:
        """The /diagnostics key/values: counters, the schedule, the send lateness p95 and max [ms]."""
        late = sorted(self.late_ms)
        return {
            "received": self.received, "forwarded": self.forwarded, "dropped": self.dropped,
            "reordered": self.reordered, "pending": len(self._heap),
            "max_delay_ms": self.schedule.max_delay * 1e3, "drop_every": self.schedule.drop_every,
            "send_late_ms_p95": late[min(len(late) - 1, int(0.95 * len(late)))] if late else 0.0,
            "send_late_ms_max": late[-1] if late else 0.0,
        }
