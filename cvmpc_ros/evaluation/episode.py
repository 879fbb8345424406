"""One episode: a controller drives the lockstep simulator to a goal through the robot's command
path (rolling trajectories into an emulated joint_trajectory_controller); ground truth judges it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.loop import ControlLoop, LoopConfig, Tick
from cvmpc_ros.errors import InputError
from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, REST_TOLERANCE, SLIP_LIMIT, EpisodeResult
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


def run_episode(controller: WaiterController, sim: Simulator, obj: ObjectSpec, goal: np.ndarray,
                *, start: str = "center", seed: int = 0, time_limit: float = 8.0,
                settle_steps: int = 5, keep_trace: bool = False,
                on_step: Callable[[StepRecord], None] | None = None) -> EpisodeResult:
    """Run until the goal is reached (at rest, for ``settle_steps`` control periods), the object
    slips > 2 cm / tips / falls, or ``time_limit`` [s] passes. ``on_step`` sees every period.

    The command path is the robot's: the controller's :class:`~cvmpc_ros.control.loop.ControlLoop`
    sends one rolling trajectory per period (lockstep: at the period's start) to the emulated
    joint_trajectory_controller, which the simulator follows at 1 kHz — the ROS nodes run the same
    objects."""
    from sim_bridge.jtc import JtcConfig, OnClock, TrajectoryExecutor

    kin = TrayKinematics(controller.panda, dtype=torch.float64)
    res = sim.reset(object=obj, start=start, seed=seed)
    controller.reset(res.q)
    controller.mppi.reset(seed=seed)
    planner = controller.planner()
    loop = ControlLoop(controller, planner, LoopConfig(sync=True, goal_tolerance=GOAL_TOLERANCE,
                                                       rest_tolerance=REST_TOLERANCE))
    loop.goal_seed = seed
    executor = TrajectoryExecutor(JtcConfig(joint_names=tuple(controller.panda.config.joint_names),
                                            update_period=sim.physics.timestep))
    executor.reset(res.q, res.time + CLOCK_START)
    why = loop.on_goal(np.asarray(goal, dtype=np.float64), loop.cfg.world_frame)
    if why:
        raise InputError(f"goal {np.asarray(goal).tolist()}: {why}")
    clocked = OnClock(executor, CLOCK_START)
    dt = controller.dt
    n_steps = round(time_limit / dt)
    alpha_max = v_max = w_max = slip_max = 0.0
    reached_at: float | None = None
    at_rest = 0
    failure = "timeout"
    step_ms: list[float] = []
    trace: dict[str, list[float]] = {"t": [], "tilt_deg": [], "speed": [], "slip_mm": [], "dist": []}
    for k in range(n_steps):
        t = res.time + CLOCK_START
        loop.on_joint_state(res.q, res.dq, t, t)
        tk = loop.tick(t, t)
        if tk is not None:
            executor.receive(tk.trajectory, now=t)
            loop.published(t)
            if tk.stepped:
                step_ms.append(tk.step_ms)
        res = sim.follow(clocked, sim.substeps)
        if on_step is not None:
            on_step(StepRecord(index=k, tick=tk, result=res, time=t))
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
