"""One episode: a controller drives the lockstep simulator to a goal through the robot's command
path (rolling trajectories into an emulated joint_trajectory_controller); ground truth judges it.

The parts are shared with :func:`cvmpc_ros.evaluation.sequence.run_goal_sequence` (several goals
after one reset): :class:`LockstepRun` (one reset, then one control period of controller, executor
and simulator per call) and :class:`GoalJudge` (one goal's metrics and end)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.loop import ControlLoop, LoopConfig, Tick
from cvmpc_ros.control.motion_bounds import MotionBounds
from cvmpc_ros.errors import InputError
from cvmpc_ros.evaluation.metrics import (
    GOAL_TOLERANCE,
    REACHED,
    REST_TOLERANCE,
    EpisodeResult,
    Settling,
    min_time_rest_to_rest,
    succeeded,
)
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.robot.kinematics import TrayKinematics, tilt_angle
from sim_bridge.simulator import CLOCK_START

if TYPE_CHECKING:
    from sim_bridge.simulator import Simulator


@dataclass(frozen=True)
class StepRecord:
    """What one control period did (for recorders): the message sent and the state it led to."""

    index: int
    tick: Tick | None  #: the period's message and its newest knot's tray state (None: nothing sent)
    result: Any  #: the simulator's StepResult at the period's end (time, q, dq, slip, poses, ...)
    time: float  #: [s] robot time of the period's start (= the message's send time)


def min_times(controller: WaiterController, sim: Simulator, p_start: np.ndarray, goal: np.ndarray
              ) -> tuple[float, float]:
    """The goal's references [s]: (friction-limited, and with the controller's tray speed limit)
    minimum time of the straight line ``p_start`` -> ``goal`` from rest to rest
    (:func:`~cvmpc_ros.evaluation.metrics.min_time_rest_to_rest`), ``a_max`` = mu g of the object
    the simulator simulates (its true mu, whatever the controller believes) and its gravity; the
    speed limit is ``tray_velocity.linear_limit`` of the controller's spec (none: the first)."""
    d = float(np.linalg.norm(np.asarray(goal, dtype=np.float64) - np.asarray(p_start, dtype=np.float64)))
    a_max = float(sim.object.mu) * float(sim.physics.gravity)
    tv = controller.spec.tray_velocity
    return (min_time_rest_to_rest(d, a_max),
            min_time_rest_to_rest(d, a_max, None if tv is None else float(tv.linear_limit)))


class _Clocked:
    """A trajectory executor read on the robot clock (simulation time + CLOCK_START)."""

    def __init__(self, executor: Any):
        self.executor = executor

    def update(self, t: float, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.executor.update(t + CLOCK_START, q, dq)  # type: ignore[no-any-return]


class LockstepRun:
    """The robot's command path in lockstep after one simulator reset: the controller's
    :class:`~cvmpc_ros.control.loop.ControlLoop` sends one rolling trajectory per period (at the
    period's start) to the emulated joint_trajectory_controller, which the simulator follows at
    1 kHz — the ROS nodes run the same objects.

    ``seed`` is recorded by the simulator and seeds the optimizer's noise at the reset and at
    every new goal (the loop's ``goal_seed``)."""

    def __init__(self, controller: WaiterController, sim: Simulator, obj: ObjectSpec, *, start: str = "center",
                 seed: int = 0, bounds: MotionBounds | None = None):
        from sim_bridge.jtc import JtcConfig, TrajectoryExecutor

        self.controller, self.sim = controller, sim
        self.kin = TrayKinematics(controller.panda, dtype=torch.float64)
        self.res = sim.reset(object=obj, start=start, seed=seed)  #: the simulator's newest StepResult
        controller.reset(self.res.q)
        controller.mppi.reset(seed=seed)
        self.loop = ControlLoop(controller, controller.planner(bounds),
                                LoopConfig(sync=True, goal_tolerance=GOAL_TOLERANCE, rest_tolerance=REST_TOLERANCE),
                                bounds)
        self.loop.goal_seed = seed
        self.executor = TrajectoryExecutor(JtcConfig(joint_names=tuple(controller.panda.config.joint_names),
                                                     update_period=sim.physics.timestep))
        self.executor.reset(self.res.q, self.res.time + CLOCK_START)
        self._clocked = _Clocked(self.executor)

    def set_goal(self, goal: np.ndarray) -> None:
        """Hand the controller loop a goal (active from the next period); InputError if it rejects it."""
        why = self.loop.on_goal(np.asarray(goal, dtype=np.float64), self.loop.cfg.world_frame)
        if why:
            raise InputError(f"goal {np.asarray(goal).tolist()}: {why}")

    def period(self) -> tuple[Tick | None, float]:
        """One control period: the loop's message (None: nothing sent) and its send time [s] (robot
        clock); :attr:`res` is the state at the period's end."""
        loop, t = self.loop, self.res.time + CLOCK_START
        loop.on_joint_state(self.res.q, self.res.dq, t, t)
        tk = loop.tick(t, t)
        if tk is not None:
            self.executor.receive(tk.trajectory, now=t)
            loop.published(t)
        self.res = self.sim.follow(self._clocked, self.sim.substeps)
        return tk, t


@dataclass
class GoalJudge:
    """One goal's ground-truth judgement, period by period (:meth:`observe`), as in the paper, by
    the episode judge (:meth:`~cvmpc_ros.evaluation.metrics.Settling.judge`) fed the *simulated*
    tray at each control period's end: reached = the tray within GOAL_TOLERANCE of the goal and at
    rest for ``settle_steps`` periods; failures, first: fallen, tipped, the slip (measured by the
    caller) > SLIP_LIMIT; else a timeout."""

    goal: Any  #: (3,) [m]
    settle_steps: int = 5
    keep_trace: bool = False
    t_start: float = 0.0  #: [s] simulation time of the goal's start (times are reported from it)
    t_min: tuple[float, float] = (math.nan, math.nan)  #: [s] the goal's :func:`min_times`
    alpha_max: float = 0.0
    v_max: float = 0.0
    w_max: float = 0.0
    slip_max: float = 0.0
    failure: str = "timeout"
    step_ms: list[float] = field(default_factory=list)
    trace: dict[str, list[float]] = field(
        default_factory=lambda: {"t": [], "tilt_deg": [], "speed": [], "slip_mm": [], "dist": []})
    settling: Settling = field(init=False)  #: the at-rest streak (times from the goal's start)

    def __post_init__(self) -> None:
        self.settling = Settling(self.settle_steps)

    @property
    def reached_at(self) -> float | None:
        """[s] from the goal's start, the first period of the at-rest streak."""
        return self.settling.reached_at

    def observe(self, kin: TrayKinematics, res: Any, tk: Tick | None, slip: float) -> bool:
        """A period that ended in state ``res`` after message ``tk``; ``slip`` [m] is this goal's
        slip at its end. Whether the goal is over (reached or failed)."""
        if tk is not None and tk.stepped:
            self.step_ms.append(tk.step_ms)
        st = kin(torch.from_numpy(res.q), torch.from_numpy(res.dq), torch.from_numpy(res.ddq_cmd))
        v = float(torch.linalg.vector_norm(st.v))
        w = float(torch.linalg.vector_norm(st.w))
        tilt = float(np.degrees(float(tilt_angle(st.R))))
        dist = float(np.linalg.norm(st.p.numpy() - self.goal))
        self.alpha_max, self.v_max, self.w_max = max(self.alpha_max, tilt), max(self.v_max, v), max(self.w_max, w)
        self.slip_max = max(self.slip_max, slip)
        if self.keep_trace:
            for key, x in (("t", res.time - self.t_start), ("tilt_deg", tilt), ("speed", v),
                           ("slip_mm", slip * 1e3), ("dist", dist)):
                self.trace[key].append(x)
        verdict = self.settling.judge(dist, float(np.hypot(v, w)), res.time - self.t_start, slip,
                                      tipped=bool(res.tipped), fallen=bool(res.fallen))
        if not verdict:
            return False
        self.failure = "" if verdict == REACHED else verdict
        return True

    def result(self, time_limit: float) -> EpisodeResult:
        reached = self.failure == ""
        return EpisodeResult(
            goal=[float(x) for x in self.goal], success=succeeded(reached, self.slip_max), reached=reached,
            slip_m=self.slip_max,
            time_s=self.reached_at if reached and self.reached_at is not None else time_limit,
            alpha_max_deg=self.alpha_max, v_max=self.v_max, omega_max=self.w_max, failure=self.failure,
            step_ms=float(np.median(self.step_ms)) if self.step_ms else 0.0,
            trace=self.trace if self.keep_trace else {},
            t_min_s=self.t_min[0], t_min_vlim_s=self.t_min[1],
        )


def run_episode(controller: WaiterController, sim: Simulator, obj: ObjectSpec, goal: np.ndarray,
                *, start: str = "center", seed: int = 0, time_limit: float = 8.0,
                settle_steps: int = 5, keep_trace: bool = False,
                on_step: Callable[[StepRecord], None] | None = None,
                bounds: MotionBounds | None = None) -> EpisodeResult:
    """Run until the goal is reached (at rest, for ``settle_steps`` control periods), the object
    slips > 2 cm / tips / falls, or ``time_limit`` [s] passes. ``on_step`` sees every period.

    The command path is the robot's (:class:`LockstepRun`); the slip is the simulator's, since
    the reset. ``bounds``: the controller node's motion bounds (every sent knot checked, the braking
    tail kept within them), None: none."""
    run = LockstepRun(controller, sim, obj, start=start, seed=seed, bounds=bounds)
    run.set_goal(goal)
    judge = GoalJudge(goal, settle_steps=settle_steps, keep_trace=keep_trace,
                      t_min=min_times(controller, sim, run.res.tray_pos, goal))
    for k in range(round(time_limit / controller.dt)):
        tk, t = run.period()
        if on_step is not None:
            on_step(StepRecord(index=k, tick=tk, result=run.res, time=t))
        if judge.observe(run.kin, run.res, tk, run.res.slip):
            break
    return judge.result(time_limit)
