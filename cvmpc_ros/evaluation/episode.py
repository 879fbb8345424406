"""One episode: a controller drives the lockstep simulator to a goal; ground truth judges it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT, EpisodeResult
from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.robot.kinematics import TrayKinematics, TrayState, tilt_angle

if TYPE_CHECKING:  # the simulator needs MuJoCo; the controller side never imports it
    from sim_bridge.simulator import Simulator


@dataclass(frozen=True)
class StepRecord:
    """What one control step did (for recorders): the command sent and the state it led to."""

    index: int
    command: Any  #: SafeCommand (q, dq, ddq) sent during the step
    tray_cmd: TrayState  #: tray state of the commanded (q, dq, ddq), world frame
    result: Any  #: the simulator's StepResult after the step (time, q, dq, slip, poses, ...)


def run_episode(controller: WaiterController, sim: Simulator, obj: ObjectSpec, goal: np.ndarray,
                *, start: str = "center", seed: int = 0, time_limit: float = 8.0,
                settle_steps: int = 5, keep_trace: bool = False,
                on_step: Callable[[StepRecord], None] | None = None) -> EpisodeResult:
    """Run until the goal is reached (at rest, for ``settle_steps`` control steps), the object
    slips > 2 cm / tips / falls, or ``time_limit`` [s] passes. ``on_step`` sees every step."""
    kin = TrayKinematics(controller.panda, dtype=torch.float64)
    res = sim.reset(object=obj, start=start, seed=seed)
    controller.reset(res.q)
    controller.mppi.reset(seed=seed)
    controller.set_goal(goal)
    dt = controller.dt
    n_steps = round(time_limit / dt)
    alpha_max = v_max = w_max = slip_max = 0.0
    reached_at: float | None = None
    at_rest = 0
    failure = "timeout"
    step_ms: list[float] = []
    trace: dict[str, list[float]] = {"t": [], "tilt_deg": [], "speed": [], "slip_mm": [], "dist": []}
    for k in range(n_steps):
        out = controller.step(res.q, res.dq)
        step_ms.append(out.step_ms)
        c = out.command
        res = sim.step((c.q, c.dq, c.ddq))
        if on_step is not None:
            tray_cmd = kin(torch.from_numpy(c.q), torch.from_numpy(c.dq), torch.from_numpy(c.ddq))
            on_step(StepRecord(index=k, command=c, tray_cmd=tray_cmd, result=res))
        st = kin(torch.from_numpy(res.q), torch.from_numpy(res.dq), torch.from_numpy(res.ddq_cmd))
        v = float(torch.linalg.vector_norm(st.v))
        w = float(torch.linalg.vector_norm(st.w))
        tilt = float(np.degrees(float(tilt_angle(st.R))))
        dist = float(np.linalg.norm(st.p.numpy() - goal))
        alpha_max, v_max, w_max = max(alpha_max, tilt), max(v_max, v), max(w_max, w)
        slip_max = max(slip_max, res.slip)
        if keep_trace:
            for key, x in (("t", res.time), ("tilt_deg", tilt), ("speed", v), ("slip_mm", res.slip * 1e3),
                           ("dist", dist)):
                trace[key].append(x)
        if res.fallen or res.tipped or res.slip > SLIP_LIMIT:
            failure = "fallen" if res.fallen else "tipped" if res.tipped else "slip"
            break
        if dist < GOAL_TOLERANCE and np.hypot(v, w) < REST_TOLERANCE:
            at_rest += 1
            if reached_at is None:
                reached_at = res.time
            if at_rest >= settle_steps:
                failure = ""
                break
        else:
            at_rest = 0
            reached_at = None
    reached = failure == ""
    return EpisodeResult(
        goal=[float(x) for x in goal], success=reached and slip_max < SLIP_LIMIT, reached=reached,
        slip_m=slip_max, time_s=reached_at if reached and reached_at is not None else time_limit,
        alpha_max_deg=alpha_max, v_max=v_max, omega_max=w_max, failure=failure,
        step_ms=float(np.median(step_ms)) if step_ms else 0.0, trace=trace if keep_trace else {},
    )
