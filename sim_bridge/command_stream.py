"""The real-time command stream of ``sim_bridge``: 50 Hz commands in, 1 kHz joint targets out.

ROS-free. The bridge pushes each ``joint_command`` as it arrives (:meth:`CommandStream.push`) and
pulls per-physics-step targets (:meth:`CommandStream.advance`) as the wall clock moves. Commands
are consumed on a grid of *segments* of one control period each (in physics steps, i.e. in
simulation time): at every segment boundary the oldest queued command starts a ruckig segment
(:class:`~sim_bridge.interpolator.JointInterpolator`) that reaches it at the next boundary.

Why a grid and a queue rather than "apply each command when it arrives": a controller computes
command k + 1 from command k, one period later. Starting each command at its arrival would turn
every millisecond of delivery jitter into a 5 % change of the segment's speed (a jerk felt by
the object on the tray). On a grid every segment lasts exactly one period, so delivery jitter up
to about half a period changes nothing. The grid's phase is locked to the arrivals: the stream
measures where in a segment commands arrive and lengthens or shortens a segment by one physics
step at a time until they arrive mid-segment (within ``phase_tolerance``). Retiming a segment
while moving costs an acceleration of about 6 v h / T^2 (5 rad/s^2 at 0.4 rad/s), so at speed
the phase is corrected only when it drifts near a boundary (``phase_tolerance_moving``); a
controller that holds the robot still before its first goal gets the lock for free.

When a boundary finds no command, the motion coasts (the acceleration ramps to zero, the velocity
is held). The missing command is late, not lost: when it arrives within the segment (at least
``min_late_steps`` before its end) it is executed over the rest of the segment, from the coasted
state, so the motion stays on the grid and its speed is kept (``late`` counts these). Arriving
later still, it waits for the next boundary like any other, and the segment then has to catch up
with a period of coasting (within the limits, by ruckig where the quintic would exceed them): a
controller that skips whole periods costs a jerk. When the newest command
is older than ``timeout`` (its stamp against the simulation clock; arrival time for unstamped
commands or stamps far ahead, i.e. a wall-clock stamp), the stream brakes to rest. More than
``max_queue`` waiting commands means the consumer fell behind: the oldest are dropped (counted).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim_bridge.interpolator import BRAKE, HOLD, JointInterpolator


@dataclass(frozen=True)
class StreamConfig:
    period_steps: int = 20  #: [steps] one control period in physics steps
    timestep: float = 0.001  #: [s] physics step
    timeout: float = 0.1  #: [s] brake when the newest command is older than this
    max_queue: int = 2  #: [-] waiting commands kept (older ones are dropped)
    phase_tolerance: float = 2.0  #: [steps] at rest, the arrival phase may be this far from mid-segment
    phase_tolerance_moving: float = 7.0  #: [steps] the same while moving (a shift then costs a jerk)
    rest_velocity: float = 0.01  #: [rad/s] below this on every joint the target counts as at rest
    phase_gain: float = 0.2  #: [-] smoothing of the measured arrival phase (exponential average)
    min_late_steps: int = 4  #: [steps] a late command still starts in the current segment with this much left


@dataclass
class StreamStats:
    commands: int = 0  #: commands pushed
    consumed: int = 0  #: commands that started a segment
    coasted: int = 0  #: segment boundaries without a command (while not braking)
    gaps: int = 0  #: of those, periods after which commands resumed (a late or skipped command)
    late: int = 0  #: commands that arrived after their boundary and were run over the rest of the segment
    dropped: int = 0  #: commands dropped from a full queue
    infeasible: int = 0  #: commands ruckig could not plan
    phase_shifts: int = 0  #: segments lengthened or shortened by one step to lock the phase
    brakes: int = 0  #: timeouts that started a stop


class CommandStream:
    """Commands on a phase-locked segment grid, interpolated by ruckig (see the module docstring).

    Args:
        interpolator: the jerk-limited interpolator (owns the current target state).
        cfg: grid, queue, timeout and phase settings.
    """

    def __init__(self, interpolator: JointInterpolator, cfg: StreamConfig):
        self.interp = interpolator
        self.cfg = cfg
        self.queue: deque[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = deque()
        self.stats = StreamStats()
        self.steps = 0  #: physics steps since reset (simulation time = t0 + steps * timestep)
        self.t0 = 0.0  #: [s] simulation time at reset
        self._seg_left = 0  #: physics steps left in the current segment (0: a boundary is due)
        self._seg_len = cfg.period_steps
        self._phase: float | None = None  #: [steps] smoothed arrival position inside a segment
        self.last_cmd_time = -math.inf  #: [s] simulation-time stamp of the newest command
        self._coast_run = 0  #: consecutive boundaries without a command

    @property
    def time(self) -> float:
        """[s] simulation time of the next sample."""
        return self.t0 + self.steps * self.cfg.timestep

    def reset(self, q: np.ndarray, t0: float) -> None:
        """At rest at q (nq,) [rad], simulation time ``t0`` [s]; forgets queued commands."""
        self.interp.reset(q)
        self.queue.clear()
        self.steps = 0
        self.t0 = float(t0)
        self._seg_left = 0
        self._seg_len = self.cfg.period_steps
        self._phase = None
        self.last_cmd_time = -math.inf
        self._coast_run = 0

    def push(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, stamp: float) -> None:
        """Queue a command that arrived now, stamped ``stamp`` [s] (simulation time; 0: unstamped)."""
        now = self.time
        if stamp == 0.0 or stamp > now + 1.0:
            stamp = now
        self.queue.append((np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64),
                           np.asarray(ddq, dtype=np.float64), stamp))
        self.stats.commands += 1
        while len(self.queue) > self.cfg.max_queue:
            self.queue.popleft()
            self.stats.dropped += 1
        self.last_cmd_time = max(self.last_cmd_time, stamp)
        into = float(self._seg_len - self._seg_left)  # [steps] where in the current segment it arrived
        if self._coast_run > 0 and len(self.queue) == 1 and self._seg_left >= self.cfg.min_late_steps:
            # the command this segment waited for: run it over the rest of the segment
            self.stats.late += 1
            self._coast_run = 0
            self._start_next(self._seg_left)
            return  # a late arrival says nothing about the phase of the on-time ones
        g = self.cfg.phase_gain
        self._phase = into if self._phase is None else (1.0 - g) * self._phase + g * into

    def advance(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint targets of the next n physics steps, (n, nq) each [rad, rad/s, rad/s^2]."""
        parts = []
        left = n
        while left > 0:
            if self._seg_left == 0:
                self._boundary()
            k = min(left, self._seg_left)
            parts.append(self.interp.advance(k))
            self._seg_left -= k
            self.steps += k
            left -= k
        if len(parts) == 1:
            return parts[0]
        q, dq, ddq = (np.concatenate(x) for x in zip(*parts, strict=True))
        return q, dq, ddq

    def _boundary(self) -> None:
        cfg = self.cfg
        length = cfg.period_steps
        mid = cfg.period_steps / 2.0
        at_rest = bool(np.all(np.abs(self.interp.dq) < cfg.rest_velocity))
        tol = cfg.phase_tolerance if at_rest else cfg.phase_tolerance_moving
        if self._phase is not None and abs(self._phase - mid) > tol:
            # arrivals early in the segment: shorten it (the next boundary comes sooner, the
            # arrivals move later inside the segments); late: lengthen it
            shift = -1 if self._phase < mid else 1
            length += shift
            self._phase -= shift
            self.stats.phase_shifts += 1
        self._seg_len = self._seg_left = length
        if self.queue:
            self.stats.gaps += self._coast_run
            self._coast_run = 0
            self._start_next(length)
            return
        if self.time - self.last_cmd_time > cfg.timeout:
            if self.interp.mode not in (BRAKE, HOLD):
                self.stats.brakes += 1
            self.interp.brake()
            self._coast_run = 0
            return
        if self.interp.mode not in (BRAKE, HOLD) and self.stats.consumed > 0:
            self.stats.coasted += 1
            self._coast_run += 1
        self.interp.coast()

    def _start_next(self, steps: int) -> None:
        """Head for the oldest queued command, reaching it in ``steps`` physics steps (coast if
        the interpolator finds no trajectory)."""
        q, dq, ddq, _ = self.queue.popleft()
        self.stats.consumed += 1
        if not self.interp.command(q, dq, ddq, steps * self.cfg.timestep):
            self.stats.infeasible += 1
            self.interp.coast()
