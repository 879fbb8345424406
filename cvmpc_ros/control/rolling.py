"""Rolling joint trajectories: what the controller sends each control period.

The robot side is a stock joint_trajectory_controller (JTC): each message replaces the running
trajectory, is sampled at the robot's clock with quintic splines between the points, and the last
point is held. The controller keeps the knots of the trajectory it sent last (one per control
period on a grid ``t_k = t0 + k T`` of the robot's clock) and, for period k, sends

    stamp t_{k-1};  points at time_from_start T, 2T, ...  =  knots k, k+1, ..., i.e.
    [k .. k+D-1]   ``commit_periods`` = D knots the previous message already held (unchanged),
    [k+D]          the new knot: one MPC step from knot k+D-1,
    [k+D+1 ..]     ``plan_periods`` knots of the optimizer's next actions (safety-filtered),
    [..]           the braking tail (:mod:`cvmpc_ros.control.braking`), the last point at rest.

Why this shape (each point is an exact state of one C2 trajectory, see
:mod:`cvmpc_ros.control.rollout`): a JTC interpolates from the running trajectory's state only
before a message's first point; after it, it samples the message's own segments. The first point,
t_k, is already past when the message arrives (it is computed during period k), and the segments
up to knot k+D-1 are the same as in the previous message. So a message arriving any time before
t_{k+D-1} changes the executed motion by nothing; after m lost messages the next one must arrive
before t_{k+D-1-m} (the robot runs an older message's plan meanwhile). With the controller's tick
in the middle of its period (:class:`~cvmpc_ros.control.loop.ControlLoop`) and D = 4 that leaves
50 ms from the tick for the step and the delivery, 30 ms after one lost message. A controller that
falls silent leaves the robot its plan and a stop the object tolerates. The price is D periods
between a new goal and the first knot that serves it.

:class:`RollingPlanner` is ROS-free: the node and the in-process evaluation call it alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvmpc_ros.control.braking import BrakingTail
from cvmpc_ros.control.joint_trajectory import JointTrajectory, rolling, sample
from cvmpc_ros.yamlio import ranged

if TYPE_CHECKING:  # the controller builds its planner: a runtime import would be circular
    from cvmpc_ros.control.controller import StepResult, WaiterController


@dataclass(frozen=True)
class RollingConfig:
    """Section ``rolling`` of a controller file."""

    #: [-] D: knots each message repeats from the previous one (from its period's start); >= 2: the
    #: running segment's two ends
    commit_periods: int = ranged(4, ge=2)
    plan_periods: int = ranged(4, ge=0)  #: [-] knots of the optimizer's plan after the new one (< the horizon)


@dataclass
class Plan:
    """One period's message and what went into it."""

    k: int  #: the period (grid index of the first point)
    trajectory: JointTrajectory  #: to send
    new_index: int  #: grid index of the MPC's new knot (-1: no step: braking / holding)
    new: tuple[np.ndarray, np.ndarray, np.ndarray] | None  #: that knot (q, dq, ddq), (nq,) each
    step: StepResult | None = None  #: the MPC step (None: no step)


class RollingPlanner:
    """The knots sent so far and the message of each period (see the module docstring).

    Args:
        controller: a :class:`~cvmpc_ros.control.controller.WaiterController` (its ``step`` and
            ``planned``).
        cfg: commit and plan lengths.
        tail: the braking tail.
        step_budget: [s] > 0, each MPC step's time budget (``WaiterController.step``: the
            optimizer's later iterations only while they fit; inf: every iteration, as lockstep).
    """

    def __init__(self, controller: WaiterController, cfg: RollingConfig, tail: BrakingTail,
                 step_budget: float = math.inf):
        if cfg.commit_periods < 2:
            raise ValueError("commit_periods must be >= 2 (the running segment's two ends)")
        if not step_budget > 0.0:
            raise ValueError(f"step_budget must be > 0 (inf: none), got {step_budget}")
        self.step_budget = float(step_budget)
        self.ctl = controller
        self.cfg = cfg
        self.tail = tail
        self.period = float(tail.period)
        self.t0 = 0.0  #: [s] robot time of grid index 0
        self._k0 = 0  #: grid index of the first stored knot
        self._q = self._v = self._a = np.zeros((1, 0))
        self._tail_from = 0  #: grid index of the knot the stored braking tail starts from
        self.last: JointTrajectory | None = None  #: the last message
        self.last_k = -1  #: its period

    # ------------------------------------------------------------ the grid
    def reset(self, q: np.ndarray, t0: float) -> None:
        """The robot at rest at q (nq,) [rad]; grid index 0 at robot time t0 [s]; nothing sent."""
        q = np.asarray(q, dtype=np.float64)
        self.t0 = float(t0)
        self._k0 = 0
        self._q, self._v, self._a = q[None].copy(), np.zeros((1, q.size)), np.zeros((1, q.size))
        self._tail_from = 0
        self.last, self.last_k = None, -1

    def index(self, t: float) -> int:
        """The period robot time t [s] lies in."""
        return math.floor((t - self.t0) / self.period + 1e-9)

    def time(self, k: int) -> float:
        """[s] robot time of grid index k."""
        return self.t0 + k * self.period

    def knot(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sent knot of grid index j (before the first: the first; after the last: the last, at rest)."""
        q, v, a = self._knots(j, 1)
        return q[0], v[0], a[0]

    def _knots(self, j: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq), each (n, nq): the sent knots of grid indices j .. j+n-1 (clamped as :meth:`knot`)."""
        i = np.clip(np.arange(j, j + n) - self._k0, 0, self._q.shape[0] - 1)
        return self._q[i], self._v[i], self._a[i]

    @property
    def at_rest(self) -> bool:
        """The sent trajectory ends at rest and every knot from now on is that rest."""
        return not np.any(self._v) and not np.any(self._a)

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, ddq) the robot should be at, at robot time t, along what was sent (JTC sampling)."""
        if self.last is None:
            return self.knot(0)
        first = self.time(self.last_k)
        if t <= first:
            return self.knot(self.last_k)
        q, dq, ddq, _ = sample(self.last, self.last.stamp, t)
        return q, dq, ddq

    def reanchor(self, q: np.ndarray, dq: np.ndarray, t: float, k: int) -> None:
        """Forget what was sent: the knots from period k on continue the state (q, dq) measured at
        robot time t [s] at constant velocity (a consistent trajectory the next message starts from)."""
        q = np.asarray(q, dtype=np.float64)
        dq = np.asarray(dq, dtype=np.float64)
        D = self.cfg.commit_periods
        dt = np.array([self.time(j) - t for j in range(k, k + D)])[:, None]
        self._k0 = k
        self._q, self._v, self._a = q + dq * dt, np.repeat(dq[None], D, 0), np.zeros((D, q.size))
        if not np.any(dq):
            self._q, self._v, self._a = self._q[:1], self._v[:1], self._a[:1]
        self._tail_from = 1 << 62  # no tail yet: a brake plans one

    # ------------------------------------------------------------ one period
    def plan(self, k: int, step: bool) -> Plan:
        """The message of period k.

        ``step``: the committed knots, one MPC step and its plan, then a new braking tail. Otherwise
        (braking, holding): what was sent from knot k on, if its braking tail starts within the
        committed knots already; else the committed knots and a tail from the last of them.
        """
        D = self.cfg.commit_periods
        new = None
        res = None
        if not step and self._tail_from <= k + D - 1:
            q, v, a = self._knots(k, max(self._q.shape[0] - (k - self._k0), D))
            tail_from = self._tail_from
        else:
            kq, kv, ka = self._knots(k, D)
            parts = [(kq, kv, ka)]
            if step:
                res = self.ctl.step(kq[-1], kv[-1], ka[-1], budget=self.step_budget)
                c = res.command
                new = (c.q, c.dq, c.ddq)
                parts.append((c.q[None], c.dq[None], c.ddq[None]))
                pq, pv, pa = self.ctl.planned(c.q, c.dq, c.ddq, self.cfg.plan_periods)
                if len(pq):
                    parts.append((pq, pv, pa))
            n_before = sum(p[0].shape[0] for p in parts)
            tail_from = k + n_before - 1
            last_q, last_v, last_a = (x[-1] for x in parts[-1])
            tq, tv, ta = self.tail(last_q, last_v, last_a)
            if len(tq):
                parts.append((tq, tv, ta))
            q, v, a = (np.concatenate([p[i] for p in parts]) for i in range(3))
        if float(np.max(np.abs(v[-1]))) < 1e-9:
            v[-1] = 0.0  # exactly at rest (a JTC rejects a last point with |v| > float32 epsilon)
            a[-1] = 0.0
        self._k0, self._q, self._v, self._a = k, q, v, a
        self._tail_from = tail_from
        traj = rolling(self.time(k - 1), self.period, q, v, a)
        self.last, self.last_k = traj, k
        return Plan(k=k, trajectory=traj, new_index=k + D if step else -1, new=new, step=res)

    def without_plan(self, plan: Plan) -> Plan:
        """``plan`` (a step's message, the last one made) without the optimizer's planned knots: the
        committed knots, the MPC's new knot and a braking tail from it. The next period's message
        starts from the same knots (the planned ones are never committed), so what the robot executes
        changes only if no further message comes: then it brakes from the new knot."""
        if plan.new is None or plan.k != self.last_k or self._k0 != plan.k:
            raise ValueError("without_plan takes the step's message just made")
        n = self.cfg.commit_periods + 1
        q, v, a = self._q[:n], self._v[:n], self._a[:n]
        tq, tv, ta = self.tail(q[-1], v[-1], a[-1])
        q, v, a = (np.concatenate([x, t]) for x, t in ((q, tq), (v, tv), (a, ta)))
        if float(np.max(np.abs(v[-1]))) < 1e-9:
            v[-1] = 0.0
            a[-1] = 0.0
        self._q, self._v, self._a = q, v, a
        self._tail_from = plan.k + n - 1
        traj = rolling(self.time(plan.k - 1), self.period, q, v, a)
        self.last = traj
        return Plan(k=plan.k, trajectory=traj, new_index=plan.new_index, new=plan.new, step=plan.step)


def start_on_arrival(traj: JointTrajectory, t_send: float) -> JointTrajectory:
    """``traj`` for a controller told to start on arrival (zero stamp): the points after robot time
    ``t_send`` [s], timed from it (only the last one, 1 ms ahead, when all are past). The robot then
    starts it when it arrives, so delivery latency shifts the motion (the robot-clock stamps of
    :class:`RollingPlanner` do not)."""
    t_abs = traj.stamp + traj.times
    keep = t_abs > t_send + 1e-6
    if not np.any(keep):
        keep[-1] = True
    times = np.maximum(t_abs[keep] - t_send, 1e-3)
    return JointTrajectory(stamp=0.0, times=times, positions=traj.positions[keep],
                           velocities=traj.velocities[keep], accelerations=traj.accelerations[keep],
                           has_velocity=traj.has_velocity[keep], has_acceleration=traj.has_acceleration[keep])
