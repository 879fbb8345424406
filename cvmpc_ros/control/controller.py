"""A named sampling-MPC controller for the Panda waiter: MPPI + Panda rollout + costs + safety.

The per-step loop: start the rollouts from the current joint *target* (re-anchored to the
measured state when tracking drifts), optimise, pass the first acceleration through the safety
filter, shift the plan. Nothing here knows whether the robot is simulated or real.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from cvmpc_ros.control.costs.base import CostTerm
from cvmpc_ros.control.costs.friction_cone import FrictionConeCost
from cvmpc_ros.control.costs.goal import GoalCost
from cvmpc_ros.control.costs.joint_limits import JointLimitCost
from cvmpc_ros.control.costs.manipulability import ManipulabilityCost
from cvmpc_ros.control.costs.posture import PostureCost
from cvmpc_ros.control.costs.stop import StopCost
from cvmpc_ros.control.costs.tray_motion import OrientationCost, TrayVelocityCost
from cvmpc_ros.control.friction import FrictionConeModel
from cvmpc_ros.control.rollout import PandaRollout, RolloutState, dt_schedule
from cvmpc_ros.control.safety import SafeCommand, SafetyFilter
from cvmpc_ros.control.spec import ControllerSpec
from cvmpc_ros.control.workspace import Workspace
from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.mpc.optimizer import MPPI
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.robot.kinematics import TrayKinematics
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
        self.rollout = PandaRollout(self.kin, costs, dts, acc * spec.safety.acceleration_fraction)
        self.mppi = MPPI(spec.mppi, self.rollout, device=self.device, dtype=dtype)
        self.safety = SafetyFilter(spec.safety, panda.config.limits, panda.q_lower, panda.q_upper)
        self.q_target: np.ndarray | None = None
        self.dq_target: np.ndarray | None = None
        self.goal: np.ndarray | None = None

    @property
    def dt(self) -> float:
        return self.spec.rollout.dt

    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Start from the measured state (arm assumed at rest unless dq is given)."""
        q = np.asarray(q, dtype=np.float64)
        self._check_state(q, dq if dq is not None else np.zeros(7))
        self.q_target = q.copy()
        self.dq_target = np.zeros(7) if dq is None else np.asarray(dq, dtype=np.float64).copy()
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

    def step(self, q_meas: np.ndarray, dq_meas: np.ndarray) -> StepResult:
        """One control step from the measured joint state; returns the next (safe) joint target."""
        t0 = time.perf_counter()
        q_meas = np.asarray(q_meas, dtype=np.float64)
        dq_meas = np.asarray(dq_meas, dtype=np.float64)
        self._check_state(q_meas, dq_meas)
        if self.goal is None:
            raise InputError("no goal set")
        if self.q_target is None or self.dq_target is None:
            self.reset(q_meas, dq_meas)
        assert self.q_target is not None and self.dq_target is not None
        if np.max(np.abs(q_meas - self.q_target)) > self.spec.rollout.reanchor_tolerance:
            self.q_target, self.dq_target = q_meas.copy(), dq_meas.copy()
        state = RolloutState(
            q=torch.as_tensor(self.q_target, dtype=self.dtype, device=self.device),
            dq=torch.as_tensor(self.dq_target, dtype=self.dtype, device=self.device),
            goal=torch.as_tensor(self.goal, dtype=self.dtype, device=self.device),
        )
        mean, info = self.mppi.optimize(state)
        ddq = mean[0].detach().to("cpu", torch.float64).numpy()
        cmd = self.safety(self.q_target, self.dq_target, ddq)
        self.mppi.shift()
        self.q_target, self.dq_target = cmd.q, cmd.dq
        return StepResult(command=cmd, step_ms=(time.perf_counter() - t0) * 1e3, info=dict(info))
