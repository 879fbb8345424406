"""Goals one after another from one reset: the lockstep reference of a real-time run.

``cvmpc bench-realtime`` and the real-time DDS test drive ``sim_bridge`` and the ``controller`` node
through a sequence of goals, each sent when the previous one is over, the arm starting wherever the
previous goal left it. :func:`run_goal_sequence` runs the same sequence in lockstep, in process,
through the same objects as :func:`~cvmpc_ros.evaluation.episode.run_episode` (its
:class:`~cvmpc_ros.evaluation.episode.LockstepRun` and
:class:`~cvmpc_ros.evaluation.episode.GoalJudge`), so a real-time run can be compared goal by goal
with what the controller does when timing plays no part.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.evaluation.episode import GoalJudge, LockstepRun, min_times
from cvmpc_ros.evaluation.metrics import EpisodeResult
from cvmpc_ros.objects import ObjectSpec

if TYPE_CHECKING:
    from cvmpc_ros.control.motion_bounds import MotionBounds
    from sim_bridge.simulator import Simulator


def sequence_goals(n: int, seed: int, start: str = "center", robot: str = "panda") -> list[np.ndarray]:
    """``n`` goals uniform in the workspace box from ``seed`` alone, the first at least the box's
    ``min_distance`` from the tray at ``start`` (of the profile ``robot``), each next one that far
    from the goal before it (where the tray starts from). Goal ``i`` differs from ``cvmpc eval``'s
    (all drawn from the start)."""
    import torch

    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.robot.kinematics import TrayKinematics
    from cvmpc_ros.robot.model import build_robot_model

    panda = build_robot_model(robot)
    q0 = torch.tensor(panda.config.home_q(start))
    prev = TrayKinematics(panda, dtype=torch.float64).pose(q0)[0].numpy()
    ws = load_workspace()
    rng = np.random.default_rng(seed)
    goals = []
    for _ in range(n):
        prev = ws.sample(rng, prev, start)
        goals.append(prev)
    return goals


def run_goal_sequence(controller: WaiterController, sim: Simulator, obj: ObjectSpec,
                      goals: Sequence[np.ndarray] | np.ndarray, *, start: str = "center", seed: int = 0,
                      time_limit_per_goal: float = 8.0, settle_steps: int = 5,
                      keep_trace: bool = False, bounds: MotionBounds | None = None,
                      on_goal: Callable[[int, EpisodeResult], None] | None = None) -> list[EpisodeResult]:
    """The goals in order after ONE simulator reset (at ``start``), each from wherever the previous
    one ended; one :class:`~cvmpc_ros.evaluation.metrics.EpisodeResult` per goal.

    The controller's loop gets goal ``i + 1`` in the period after goal ``i`` is over, i.e. reached
    (the tray at rest within the goal tolerance for ``settle_steps`` periods), failed (slip, tipped,
    fallen) or ``time_limit_per_goal`` [s] past — the judgement of
    :func:`~cvmpc_ros.evaluation.episode.run_episode`, per goal. ``seed`` seeds the optimizer's
    noise at every goal, as ``run_episode`` does (the controller node uses its configuration's seed:
    pass ``controller.mppi.config.seed`` to match it).

    What is reported per goal, times from the goal's start (the period its message was sent in):

    * ``slip_m``: the largest displacement of the object on the tray during the goal, measured from
      where it was when the goal started (the simulator's own slip counts from the reset; the first
      goal's is exactly that). A slip over 2 cm ends the goal as ``failure`` 'slip'.
    * ``time_s``: when the tray first reached the goal for good (the time limit if not reached).
    * the maximum tilt and tray speeds during the goal, the median MPC step.
    * ``t_min_s``: the friction-limited minimum time of the straight line from where the tray is
      at the goal's start (:func:`~cvmpc_ros.evaluation.episode.min_times`).

    An object that fell or tipped stays so: every later goal ends at its first period with the same
    failure (the arm still moves; nothing is judged).

    ``on_goal(i, result)`` is called as goal ``i`` is over (before the next one starts).

    Raises:
        InputError: a goal the controller rejects (outside the workspace, non-finite), before anything runs.
    """
    from cvmpc_ros.errors import CvmpcError, InputError

    goals = [np.asarray(g, dtype=np.float64) for g in goals]
    for g in goals:
        try:
            controller.workspace.check(g)
        except CvmpcError as exc:
            raise InputError(f"goal {g.tolist()}: {exc}") from exc
    run = LockstepRun(controller, sim, obj, start=start, seed=seed, bounds=bounds)
    n_steps = round(time_limit_per_goal / controller.dt)
    results: list[EpisodeResult] = []
    for goal in goals:
        run.set_goal(goal)
        p_start = run.res.object_pos.copy()
        judge = GoalJudge(goal, settle_steps=settle_steps, keep_trace=keep_trace, t_start=run.res.time,
                          t_min=min_times(controller, sim, run.res.tray_pos, goal))
        for _ in range(n_steps):
            tk, _t = run.period()
            slip = float(np.linalg.norm(run.res.object_pos - p_start))
            if judge.observe(run.kin, run.res, tk, slip):
                break
        results.append(judge.result(time_limit_per_goal))
        if on_goal is not None:
            on_goal(len(results) - 1, results[-1])
    return results
