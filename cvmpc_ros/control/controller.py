"""A named sampling-MPC controller for the Panda waiter: MPPI + Panda rollout + costs + safety.

One step: start the rollouts from a knot of the commanded trajectory (q, dq, ddq), optimise, pass
the first acceleration through the safety filter (the next knot), shift the plan. Which knot, and
when to re-anchor to the measured state, is the caller's choice
(:class:`~cvmpc_ros.control.rolling.RollingPlanner`). Nothing here knows whether the robot is
simulated or real.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from cvmpc_ros.control.approach_guide import ApproachGuide
from cvmpc_ros.control.braking import BrakingTail
from cvmpc_ros.control.costs.base import CostTerm
from cvmpc_ros.control.costs.friction_cone import FrictionConeCost
from cvmpc_ros.control.costs.goal import GoalCost
from cvmpc_ros.control.costs.joint_limits import JointLimitCost
from cvmpc_ros.control.costs.manipulability import ManipulabilityCost
from cvmpc_ros.control.costs.posture import PostureCost
from cvmpc_ros.control.costs.stop import StopCost
from cvmpc_ros.control.costs.tray_motion import OrientationCost, TrayVelocityCost
from cvmpc_ros.control.friction import FrictionConeModel
from cvmpc_ros.control.motion_bounds import MotionBounds
from cvmpc_ros.control.rolling import RollingPlanner
from cvmpc_ros.control.rollout import PandaRollout, RolloutState, dt_schedule
from cvmpc_ros.control.safety import SafeCommand, SafetyFilter
from cvmpc_ros.control.spec import ControllerSpec
from cvmpc_ros.control.workspace import Workspace
from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.mpc.optimizer import MPPI
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.robot.kinematics import TrayKinematics, TrayState
from cvmpc_ros.robot.model import PandaModel


@dataclass
class StepResult:
    command: SafeCommand
    step_ms: float  #: [ms] wall time of the whole step
    info: dict[str, float] = field(default_factory=dict)


def build_costs(spec: ControllerSpec, panda: PandaModel, rollout_t: torch.Tensor, obj: ObjectSpec | None,
                dtype: torch.dtype, device: torch.device) -> list[CostTerm]:
    """The spec's cost terms (weighted), in a fixed order."""

    def t(x: np.ndarray | Sequence[float]) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=dtype, device=device)

    lim = panda.config.limits
    costs: list[CostTerm] = [
        GoalCost(spec.goal),
        JointLimitCost(spec.joint_limits, t(panda.q_lower), t(panda.q_upper), t(lim.velocity),
                       t(lim.acceleration)),
        StopCost(spec.stop, t(lim.acceleration), rollout_t),
    ]
    if spec.manipulability is not None:
        costs.append(ManipulabilityCost(spec.manipulability))
    if spec.posture is not None:
        costs.append(PostureCost(spec.posture, t(panda.config.home_q("center"))))
    if spec.tray_velocity is not None:
        costs.append(TrayVelocityCost(spec.tray_velocity))
    if spec.orientation is not None:
        costs.append(OrientationCost(spec.orientation))
    if spec.friction_cone is not None:
        if obj is None:
            raise ConfigError(f"controller '{spec.name}' has a friction-cone cost: it needs the object",
                              path=spec.source, field="friction_cone")
        nominal = obj.with_properties(mu=spec.nominal.mu, mass=spec.nominal.mass)
        model = FrictionConeModel(nominal, spec.friction_model, dtype=dtype, device=device)
        costs.append(FrictionConeCost(spec.friction_cone, model))
    return costs


class WaiterController:
    """Sampling MPC for the waiter task.

    Args:
        spec: the named controller configuration.
        panda: robot model (kinematics and limits).
        obj: the object as the controller believes it (only used by a friction-cone cost).
        workspace: goals outside it are rejected.
        extra_costs: more cost terms (e.g. the value ensemble), appended after the spec's.
    """

    def __init__(self, spec: ControllerSpec, panda: PandaModel, obj: ObjectSpec | None, workspace: Workspace,
                 *, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                 extra_costs: Sequence[CostTerm] = ()):
        self.spec = spec
        self.panda = panda
        self.workspace = workspace
        self.device = torch.device(device)
        self.dtype = dtype
        self.kin = TrayKinematics(panda, dtype=dtype, device=self.device)
        r = spec.rollout
        dts = dt_schedule(spec.mppi.horizon, r.dt, r.n_uniform, r.dt_max)
        t_h = torch.cumsum(torch.tensor(dts, dtype=dtype, device=self.device), 0)
        costs = build_costs(spec, panda, t_h, obj, dtype, self.device) + list(extra_costs)
        acc = torch.tensor(panda.config.limits.acceleration, dtype=dtype, device=self.device)
        bound = acc * spec.safety.acceleration_fraction
        guide = None
        if spec.approach_guide is not None:
            goal_cost = next(c for c in costs if isinstance(c, GoalCost))
            guide = ApproachGuide(spec.approach_guide, goal_cost, panda.tray_pose_jacobian,
                                  torch.tensor(dts, dtype=dtype, device=self.device), (-bound, bound),
                                  (panda.q_lower, panda.q_upper), r.basis_radius, r.basis_damping)
        self.rollout = PandaRollout(self.kin, costs, dts, bound, basis_radius=r.basis_radius,
                                    basis_damping=r.basis_damping, approach_guide=guide)
        self.mppi = MPPI(spec.mppi, self.rollout, device=self.device, dtype=dtype)
        self.safety = SafetyFilter(spec.safety, panda.config.limits, panda.q_lower, panda.q_upper)
        self.goal: np.ndarray | None = None

    @property
    def dt(self) -> float:
        return self.spec.rollout.dt

    def panda_tray_states(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> TrayState:
        """Tray states of a few (M, nq) joint states by Pinocchio (float64 torch fields (M, ...)):
        for a handful of states much cheaper than the batched torch recursion."""
        st = self.panda.tray_states(q, dq, ddq)
        return TrayState(*(torch.from_numpy(st[k]) for k in ("p", "R", "v", "w", "a", "alpha")))

    def planner(self, bounds: MotionBounds | None = None, step_budget: float = math.inf) -> RollingPlanner:
        """A rolling-trajectory planner over this controller (spec sections ``rolling``, ``braking``;
        ``step_budget`` [s]: each MPC step's, see :meth:`step`; real time only, inf: none):
        the braking tail checks the object with the friction-cone model where this controller has
        one, else with the tray bound ``braking.mu``; it keeps the joint limits of the safety filter
        and, given ``bounds``, the motion bounds (the box and the table the loop checks), which the
        approach guide (where this controller has one) is then checked against too."""
        lim = self.panda.config.limits
        cone = next((c for c in self.rollout.costs if isinstance(c, FrictionConeCost)), None)
        violation, mu = None, None
        if cone is not None:
            model64 = FrictionConeModel(cone.model.obj, cone.model.cfg, dtype=torch.float64)
            violation, mu = model64.violation, model64.mu
        tail = BrakingTail(self.spec.braking, self.dt, np.asarray(lim.acceleration), np.asarray(lim.jerk),
                           self.panda_tray_states, violation, mu, q_lower=self.safety.lo, q_upper=self.safety.hi,
                           velocity_bounds=self.safety.velocity_bounds,
                           bounds_excess=None if bounds is None else bounds.excess,
                           a_hard=self.safety.a_max, j_hard=self.safety.j_max)
        if self.rollout.approach_guide is not None:  # the guide keeps the bounds the planner keeps
            self.rollout.approach_guide.keep_within(bounds)
        return RollingPlanner(self, self.spec.rolling, tail, step_budget=step_budget)

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """A fresh start at the measured state (checked; arm at rest unless dq is given): the
        optimizer's plan and the safety filter's memory are reset."""
        q = np.asarray(q, dtype=np.float64)
        self._check_state(q, dq if dq is not None else np.zeros(7))
        self.mppi.reset()
        self.safety.reset()

    def set_goal(self, goal: np.ndarray) -> None:
        """Set the tray goal position [m] (world); InputError if non-finite or outside the workspace."""
        self.goal = self.workspace.check(goal)

    @staticmethod
    def _check_state(q: np.ndarray, dq: np.ndarray) -> None:
        if q.shape != (7,) or np.asarray(dq).shape != (7,):
            raise InputError(f"joint state must have 7 entries, got q {q.shape}, dq {np.asarray(dq).shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise InputError(f"non-finite joint state q={q.tolist()} dq={np.asarray(dq).tolist()}")

    def step(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray | None = None,
             budget: float = math.inf) -> StepResult:
        """One control step from the knot (q, dq, ddq) [rad, rad/s, rad/s^2] (ddq None: zero);
        returns the next knot, one period later, through the safety filter. ``budget`` [s]: the
        optimizer's later iterations run only while predicted to end within it of the step's
        start (:meth:`MPPI.optimize`'s deadline; inf: all of them)."""
        t0 = time.perf_counter()
        q = np.asarray(q, dtype=np.float64)
        dq = np.asarray(dq, dtype=np.float64)
        a0 = np.zeros_like(q) if ddq is None else np.asarray(ddq, dtype=np.float64)
        self._check_state(q, dq)
        if self.goal is None:
            raise InputError("no goal set")
        state = RolloutState(
            q=torch.as_tensor(q, dtype=self.dtype, device=self.device),
            dq=torch.as_tensor(dq, dtype=self.dtype, device=self.device),
            goal=torch.as_tensor(self.goal, dtype=self.dtype, device=self.device),
            ddq=torch.as_tensor(a0, dtype=self.dtype, device=self.device),
        )
        mean, info = self.mppi.optimize(state, deadline=t0 + budget)
        request = mean[0].detach().to("cpu", torch.float64).numpy()
        self.safety.ddq_prev = a0.copy()
        cmd = self.safety(q, dq, request)
        self.mppi.shift()
        return StepResult(command=cmd, step_ms=(time.perf_counter() - t0) * 1e3, info=dict(info))

    def warm_up(self, steps: int = 3) -> None:
        """A few MPC steps from the 'center' start (so that the first real step is not slow), then
        forgotten: no goal, the optimizer and the filter reset."""
        q0 = self.panda.config.home_q("center")
        self.reset(q0)
        p0 = self.kin.pose(torch.as_tensor(q0, dtype=self.dtype, device=self.device))[0].detach().cpu().numpy()
        lo, hi = np.array(self.workspace.lower), np.array(self.workspace.upper)
        self.set_goal(np.clip(p0.astype(np.float64) + np.array([0.05, 0.05, 0.0]), lo, hi))
        q, dq = q0, np.zeros_like(q0)
        for _ in range(steps):
            c = self.step(q, dq).command
            q, dq = c.q, c.dq
        self.reset(q0)
        self.goal = None

    def planned(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, periods: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The knots of the next ``periods`` periods after the knot (q, dq, ddq) from the optimizer's
        current plan (after :meth:`step`, its next actions), through a copy of the safety filter;
        the chain stops before a knot that would need a position clamp or is not finite.

        Returns (q, dq, ddq), each (n, nq) with n <= periods.
        """
        saved = (self.safety.ddq_prev.copy(), self.safety.last)
        plan = self.mppi.mean[:periods].detach().to("cpu", torch.float64).numpy()
        out: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        try:
            self.safety.ddq_prev = np.asarray(ddq, dtype=np.float64).copy()
            for a in plan:
                cmd = self.safety(q, dq, a)
                if cmd.rejected or "position" in cmd.reason or \
                        not all(np.all(np.isfinite(x)) for x in (cmd.q, cmd.dq, cmd.ddq)):
                    break
                out.append((cmd.q, cmd.dq, cmd.ddq))
                q, dq = cmd.q, cmd.dq
        finally:
            self.safety.ddq_prev, self.safety.last = saved
        nq = len(np.asarray(q))
        if not out:
            e = np.zeros((0, nq))
            return e, e.copy(), e.copy()
        return tuple(np.stack(x) for x in zip(*out, strict=True))  # type: ignore[return-value]
