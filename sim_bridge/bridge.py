"""The sim_bridge node's logic, ROS-free: the robot clock, ``~/reset``'s clock grid, lockstep and
real-time stepping, and what to publish when (:mod:`sim_bridge.node` only wires it to topics).

All stamps are *robot* time: the clock starts at :data:`sim_bridge.simulator.CLOCK_START` (a JTC
reads a zero stamp as "now") and never runs backwards. :meth:`BridgeCore.reset` restarts the
simulator and the executor (holding the start configuration) and, if the simulation ran since the
last reset, the clock jumps to the next multiple of :data:`RESET_CLOCK_GRID` (100 s) at least
:data:`RESET_GAP` (0.1 s) ahead. A stamped trajectory still in flight from before the reset (its
first point more than half the gap before it) is told apart and ignored, not judged against the new
clock — the robot was moved under it. And every episode after a reset starts at a round clock value
that does not depend on how long the one before ran (how many periods a controller answered while
braking is a matter of process timing): the emulated JTC and a controller compute with absolute
clock times, whose rounding differs from one offset to the next at 1e-16, which an MPC can amplify;
with the same clock values a lockstep run repeats bit for bit (the goals of ``cvmpc demo`` start at
101, 201, 301, ... s while each runs under 99.9 s). Such a jump is over a second (unless an episode
ended within a second below a multiple of 100 s), so a controller starts a new time grid at the
reset state (:mod:`cvmpc_ros.control.loop`).

Modes (parameter ``sync``):

* real time (default): a thread paced by the monotonic clock at ``joint_state_rate`` (500 Hz:
  every 2 ms) advances the physics (1 kHz steps, the executor updated at each) to the wall clock
  (a bridge that falls more than 0.1 s behind lets the simulation clock slow down instead of
  jumping) and publishes ``/joint_states`` each tick, ``/clock`` at ``clock_rate``. A message is
  handed to the executor on arrival and taken at the next update; after its last point the
  executor holds it.
* sync (lockstep): every valid message is handed to the executor, then exactly one control period
  is simulated and the state is published once (as the in-process evaluation,
  :func:`cvmpc_ros.evaluation.episode.run_episode`, does); a rejected message advances nothing.
  Until the first valid message (and again after a reset) the current state is republished at
  2 Hz with an unchanged stamp so that a lockstep controller can start; a controller should
  answer each new stamp once.

Ground truth (``/sim/tray_pose``, ``/sim/object_pose``, ``/sim/slip``) is published once per control
period, ``/sim/markers`` (tray, object, goal of the last ``/goal_pose``) at ``marker_rate``, and
``/diagnostics`` (the executor's counters: messages received, rejected with the last reason,
replaced, command timeouts, the least time left at receipt; real-time lag) at 1 Hz.

The stepping is :meth:`BridgeCore.step_sync` (lockstep) and :meth:`BridgeCore.tick` (real time,
every tick of a :class:`Pacer`). Wall times are arguments, so all of this runs on a fake clock in
the tests.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from cvmpc_ros.control.joint_trajectory import JointTrajectory, RawTrajectory
from cvmpc_ros.errors import ConfigError
from sim_bridge.jtc import JtcConfig, OnClock, TrajectoryExecutor
from sim_bridge.markers import scene_markers
from sim_bridge.simulator import CLOCK_START

if TYPE_CHECKING:
    from sim_bridge.simulator import Simulator, StepResult

#: [s] the least jump of the robot clock at a ~/reset after motion: a trajectory whose first point
#: lies more than half of it before the reset was computed before it and is ignored
RESET_GAP = 0.1
#: [s] a ~/reset after motion puts the robot clock on the next multiple of this (at least RESET_GAP
#: ahead), so that every episode after a reset starts at the same round clock value whatever the
#: one before it left (how many periods the controller answered while braking depends on process
#: timing): the JTC's and the controller's absolute clock times then round alike from one run to
#: the next, and a lockstep run repeats bit for bit
RESET_CLOCK_GRID = 100.0

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def rejection_kind(reason: str) -> str:
    """A rejection reason without its numbers: a new kind of rejection is always logged, repeats of
    one kind (whatever their stamps or values) are throttled."""
    return _NUMBER.sub("#", reason)


class RejectionLog:
    """Which rejections to log unthrottled: the first of each new kind (:func:`rejection_kind`)."""

    def __init__(self) -> None:
        self._last_kind = ""

    def is_new_kind(self, reason: str) -> bool:
        """Whether ``reason`` is of another kind than the last one (and remember it)."""
        kind = rejection_kind(reason)
        if kind == self._last_kind:
            return False
        self._last_kind = kind
        return True


def offset_after_reset(t_offset: float, sim_time: float) -> float:
    """[s] The robot clock at a ``~/reset`` minus ``CLOCK_START``, from ``t_offset``, the same at the
    previous reset, and ``sim_time``, the simulated time since it: unchanged if the simulation has
    not run (nothing to tell apart), else the next multiple of :data:`RESET_CLOCK_GRID` at least
    :data:`RESET_GAP` ahead of the clock now."""
    if sim_time <= 0.0:
        return t_offset
    return math.ceil((t_offset + sim_time + RESET_GAP) / RESET_CLOCK_GRID) * RESET_CLOCK_GRID


@dataclass(frozen=True)
class BridgeConfig:
    """The node's parameters that the core uses (``config/sim_bridge.yaml``)."""

    start: str = "center"  #: start configuration of the robot profile
    sync: bool = False  #: lockstep: one control period per valid message
    joint_state_rate: float = 500.0  #: [Hz] real time: /joint_states (one tick each)
    clock_rate: float = 100.0  #: [Hz] real time: /clock, at most joint_state_rate
    marker_rate: float = 10.0  #: [Hz] /sim/markers
    interpolate_from_desired_state: bool = True  #: JTC
    allow_nonzero_velocity_at_trajectory_end: bool = False  #: JTC
    cmd_timeout: float = 0.0  #: [s] JTC (0: off)
    max_lag: float = 0.1  #: [s] real time: beyond this behind the wall clock the sim clock slows down

    def __post_init__(self) -> None:
        for name in ("joint_state_rate", "clock_rate", "marker_rate", "max_lag"):
            v = getattr(self, name)
            if not 0.0 < v < math.inf:
                raise ConfigError(f"must be a finite number > 0, got {v}", field=name)
        if not 0.0 <= self.cmd_timeout < math.inf:
            raise ConfigError(f"must be a finite number >= 0, got {self.cmd_timeout}", field="cmd_timeout")


@dataclass(frozen=True)
class Publication:
    """What to publish after a reset or a step: the state at ``stamp`` (robot clock), always on
    /joint_states, and on /sim/* (``truth``), /clock and /sim/markers where flagged."""

    res: StepResult
    stamp: float  #: [s] robot clock
    truth: bool
    clock: bool
    markers: bool


class BridgeCore:
    """The simulated robot and its emulated JTC on the robot clock (not thread-safe: the node locks).
    It starts reset (:meth:`current` is the start state).

    Args:
        sim: the simulator (its physics step is the JTC's update period).
        config: the node's parameters.
        wall: [s] the wall clock now (monotonic); real time runs from there.
    """

    def __init__(self, sim: Simulator, config: BridgeConfig, wall: float):
        self.sim, self.cfg = sim, config
        self.names = list(sim.panda_cfg.joint_names)
        self.period = sim.config.control_period  #: [s] control period
        self.h = sim.physics.timestep  #: [s] physics step = JTC update period
        self.jtc = TrajectoryExecutor(JtcConfig(
            joint_names=tuple(self.names), update_period=self.h,
            interpolate_from_desired_state=config.interpolate_from_desired_state,
            allow_nonzero_velocity_at_trajectory_end=config.allow_nonzero_velocity_at_trajectory_end,
            cmd_timeout=config.cmd_timeout))
        #: [s] robot clock of the last reset that moved the clock (None: none yet): a stamped
        #: trajectory whose first point lies more than RESET_GAP / 2 before it is ignored
        self.reset_at: float | None = None
        #: [s] robot clock of the last reset minus CLOCK_START: 0 or a multiple of RESET_CLOCK_GRID
        #: (the clock never goes back)
        self.t_offset = 0.0
        self.clocked = OnClock(self.jtc, CLOCK_START)
        self.max_catchup = max(1, round(config.max_lag / self.h))  #: [steps] beyond this the sim clock slows
        self.marker_every = max(1, round(1.0 / (config.marker_rate * self.h)))  #: [steps]
        self.marker_periods = max(1, round(self.marker_every / sim.substeps))  #: sync: [periods]
        self.clock_every = max(1, round(config.joint_state_rate / config.clock_rate))  #: [ticks] per /clock
        tsz = sim.panda_cfg.tray.size
        self.tray_size = (float(tsz[0]), float(tsz[1]), float(tsz[2]))
        self.goal: np.ndarray | None = None  #: (3,) [m] the last /goal_pose, for the markers
        self.n_ticks = 0  #: real-time ticks that stepped
        self.lag_steps = 0  #: physics steps given up to stay near real time (the sim clock slowed)
        self.idle = True  #: sync: republish the state until the first valid command
        self.wall0 = wall
        self.reset(wall)  # publish current() once the publishers exist

    def now(self) -> float:
        """[s] the published robot clock (also the executor's)."""
        return CLOCK_START + self.t_offset + self.sim.time

    def steps(self) -> int:
        """Physics steps since the last reset."""
        return round(self.sim.time / self.h)

    res: StepResult  #: the newest state

    def current(self, truth: bool = True, clock: bool = True, markers: bool = False) -> Publication:
        """The newest state, stamped now."""
        return Publication(self.res, self.now(), truth, clock, markers)

    def reset(self, wall: float) -> Publication:
        """Back to the start, holding it, nothing pending; after motion the clock jumps (module doc).
        ``wall`` [s]: real time restarts from there."""
        offset = offset_after_reset(self.t_offset, self.sim.time)
        if offset != self.t_offset:
            self.t_offset, self.reset_at = offset, CLOCK_START + offset
        self.res = self.sim.reset(start=self.cfg.start)
        self.clocked.offset = CLOCK_START + self.t_offset
        self.jtc.reset(self.res.q, self.now())
        self.wall0 = wall
        self.idle = True
        return self.current()

    def receive(self, raw: RawTrajectory | JointTrajectory) -> bool:
        """Hand a message to the executor (taken at the next update); False: computed before the last
        reset, ignored.

        Raises:
            TrajectoryRejected: JTC would drop it (counted in ``jtc.stats``).
        """
        not_before = None if self.reset_at is None else self.reset_at - RESET_GAP / 2
        return self.jtc.receive(raw, now=self.now(), not_before=not_before)

    def step_sync(self) -> Publication:
        """Lockstep: one control period of the executor, then the state (and the markers every
        ``marker_rate`` of simulated time).

        Raises:
            CvmpcError: the step failed (the state is unchanged).
        """
        self.idle = False
        self.res = self.sim.follow(self.clocked, self.sim.substeps)
        return self.current(markers=round(self.sim.time / self.period) % self.marker_periods == 0)

    def idle_publication(self) -> Publication | None:
        """Sync, until the first valid message after a reset: the current state again (same stamp)."""
        return self.current() if self.idle else None

    def tick(self, wall: float) -> Publication | None:
        """Real time: advance the physics to ``wall`` [s] (at most ``max_lag`` of it at once); None
        when no step is due. Ground truth once per control period, /clock every ``clock_every``-th
        tick, markers every ``marker_every`` steps.

        Raises:
            CvmpcError: the step failed.
        """
        before = self.steps()
        n = int((wall - self.wall0) / self.h) - before
        if n <= 0:
            return None
        if n > self.max_catchup:  # far behind: slow the simulation clock down instead of jumping
            self.lag_steps += n - self.max_catchup
            self.wall0 += (n - self.max_catchup) * self.h
            n = self.max_catchup
        self.res = self.sim.follow(self.clocked, n)
        after = self.steps()
        per = self.sim.substeps
        self.n_ticks += 1
        return self.current(truth=after // per != before // per, clock=self.n_ticks % self.clock_every == 0,
                                 markers=after // self.marker_every != before // self.marker_every)

    def markers(self) -> list[Any]:
        """The scene's markers (tray, object, goal if set) as :func:`sim_bridge.markers.scene_markers` gives them."""
        return scene_markers(self.res, self.tray_size, self.sim.object, self.goal)

    def describe(self) -> str:
        """One line on what runs, for the start-up log."""
        c = self.cfg
        return (f"object '{self.sim.object.name}', start '{c.start}', tracking '{self.sim.tracking}', "
                f"{'sync (lockstep)' if c.sync else f'real-time, {c.joint_state_rate:g} Hz states'}"
                f", control period {self.period:g} s, JTC at {1.0 / self.h:g} Hz (interpolate_from_desired_state "
                f"{str(c.interpolate_from_desired_state).lower()}, cmd_timeout {c.cmd_timeout:g} s)")

    def diagnostic_values(self) -> dict[str, object]:
        """The /diagnostics key/values: the executor's counters, the mode, the real-time lag."""
        st = self.jtc.stats
        return {"mode": "sync" if self.cfg.sync else "real-time", "tracking": self.sim.tracking,
                "received": st.received, "rejected": st.rejected, "replaced": st.replaced,
                "timeouts": st.timeouts, "ignored_before_reset": st.ignored,
                "last_rejection": st.last_rejection,
                "min_time_left_ms": st.min_time_left * 1e3 if math.isfinite(st.min_time_left) else "none",
                "holding": self.jtc.holding, "lag_ms": self.lag_steps * self.h * 1e3,
                "sim_time": f"{self.now():.3f}"}


class Pacer:
    """A fixed-rate loop on a monotonic clock: :meth:`wait` sleeps until the next tick; a loop more
    than ``restart_after`` behind (the machine stalled) restarts its pacing from now.

    Args:
        period: [s] between ticks.
        clock: [s] monotonic time (a fake one in tests).
        sleep: sleeps the seconds given.
    """

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, restart_after: float = 0.1):
        self.period, self.clock, self.sleep, self.restart_after = period, clock, sleep, restart_after
        self.next_t = clock()

    def wait(self) -> None:
        self.next_t += self.period
        delay = self.next_t - self.clock()
        if delay > 0.0:
            self.sleep(delay)
        elif delay < -self.restart_after:
            self.next_t = self.clock()


def run_paced(pacer: Pacer, tick: Callable[[], None], stopping: Callable[[], bool],
              on_error: Callable[[Exception], None]) -> None:
    """``tick()`` at every tick of ``pacer`` until ``stopping()``; an exception is handed to
    ``on_error`` and the loop goes on (the simulated robot stays alive), unless it came while stopping
    (Ctrl-C: the context went away under the publishers)."""
    while not stopping():
        pacer.wait()
        try:
            tick()
        except Exception as exc:
            if stopping():
                break
            on_error(exc)
