"""Benchmarks of the lockstep simulator: physics speed and joint-tracking accuracy.

Both follow a joint trajectory through the emulated joint_trajectory_controller
(:class:`sim_bridge.jtc.TrajectoryExecutor`, one update per physics step), as the robot side of
the command path does. ``python -m sim_bridge.bench`` prints both reports once (the tracking
report for every tracking mode).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from cvmpc_ros.control.joint_trajectory import JointTrajectory, rolling
from sim_bridge.jtc import JtcConfig, TrajectoryExecutor
from sim_bridge.simulator import Simulator
from sim_bridge.tracking import TRACKING_MODES

#: [-] fraction of the datasheet velocity / acceleration limits the test trajectory reaches
LIMIT_FRACTION = 0.8
#: [s] duration of the fast tracking trajectory
TRAJECTORY_SECONDS = 5.0
#: [rad] the fast trajectory's swing stays this far below the upper position limits
POSITION_ROOM = 0.1

#: (n,) times [s] -> (q, dq, ddq), each (n, 7) [rad, rad/s, rad/s^2]
Motion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def fast_motion(sim: Simulator, fraction: float = LIMIT_FRACTION) -> Motion:
    """A fast analytic joint motion from the current state (at rest) of ``sim``.

    Every joint follows ``q0 + A (1 - cos(w t))`` with ``A w = fraction * dq_max`` and
    ``A w^2 = fraction * ddq_max`` (datasheet limits of the robot profile): velocity and
    acceleration peak at ``fraction`` of the limits, unless the swing ``2 A`` would pass the upper
    position limit (less :data:`POSITION_ROOM`): then ``A`` is cut to fit (and the peaks are lower;
    the FR3's fast wrist, 5.26 rad/s at 10 rad/s^2, would swing 4.4 rad). ``t`` is the time since
    the current state.
    """
    lim = sim.panda_cfg.limits
    vmax = np.array(lim.velocity)
    amax = np.array(lim.acceleration)
    w = amax / vmax  # [rad/s] so that A w = f vmax and A w^2 = f amax
    q0 = sim.result().q
    q_hi = np.array(lim.position_upper) if lim.position_upper is not None else sim._q_hi
    amp = np.minimum(fraction * vmax / w, 0.5 * np.maximum(q_hi - POSITION_ROOM - q0, 0.0))  # [rad]
    t0 = sim.time

    def at(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        wt = w * (np.asarray(t, dtype=np.float64)[:, None] - t0)
        return q0 + amp * (1.0 - np.cos(wt)), amp * w * np.sin(wt), amp * w * w * np.cos(wt)

    return at


def trajectory_of(sim: Simulator, motion: Motion, seconds: float) -> JointTrajectory:
    """``motion`` as one JointTrajectory: a point per control period (q, dq, ddq) over ``seconds``.

    Stamped 0 (starts at the executor's next update, i.e. now); the first point is one period ahead.
    """
    T = sim.config.control_period
    m = max(1, round(seconds / T))
    q, dq, ddq = motion(sim.time + T * np.arange(1, m + 1))
    return rolling(0.0, T, q, dq, ddq)


def fast_trajectory(sim: Simulator, seconds: float = TRAJECTORY_SECONDS,
                    fraction: float = LIMIT_FRACTION) -> JointTrajectory:
    """The fast motion (:func:`fast_motion`) from the current state as one JointTrajectory.

    Its last point is not at rest: follow it with ``executor(sim, allow_nonzero_end=True)``.
    """
    return trajectory_of(sim, fast_motion(sim, fraction), seconds)


def executor(sim: Simulator, trajectory: JointTrajectory | None = None, *,
             allow_nonzero_end: bool = False) -> TrajectoryExecutor:
    """A JTC executor at the physics rate holding ``sim``'s current pose, given ``trajectory`` now."""
    ex = TrajectoryExecutor(JtcConfig(joint_names=tuple(sim.panda_cfg.joint_names),
                                      update_period=sim.physics.timestep,
                                      allow_nonzero_velocity_at_trajectory_end=allow_nonzero_end))
    ex.reset(sim.result().q, sim.time)
    if trajectory is not None:
        ex.receive(trajectory, sim.time)
    return ex


def tracking_report(seed: int = 0, object: str = "cube", tracking: str | None = None,
                    robot: str = "panda") -> dict[str, float | list[float]]:
    """Joint-tracking error of the emulated robot on the fast 5 s trajectory.

    The trajectory (a point per control period, followed through the JTC executor's quintic
    splines at 1 kHz) is tracked by the joint controller of ``tracking`` (default: ``config/sim.yaml``).
    The error is measured at the end of every control period against the analytic motion.

    Returns:
        {"max_error_rad": max over joints and periods [rad], "rms_error_rad": RMS over both [rad],
        "max_error_per_joint_rad": (7,) list, "rms_error_per_joint_rad": (7,) list,
        "max_velocity_error_rad_s": [rad/s], "saturated_periods": number of periods in which some
        torque hit its limit, "seconds": trajectory length [s]}.
    """
    sim = Simulator(object, robot=robot, tracking=tracking)
    sim.reset(seed=seed)
    motion = fast_motion(sim)
    ex = executor(sim, trajectory_of(sim, motion, TRAJECTORY_SECONDS), allow_nonzero_end=True)
    errs, verrs, sat = [], [], 0
    for _ in range(round(TRAJECTORY_SECONDS / sim.config.control_period)):
        r = sim.follow(ex, sim.substeps)
        q, dq, _ = motion(np.array([r.time]))
        errs.append(r.q - q[0])
        verrs.append(r.dq - dq[0])
        sat += int(r.saturated.any())
    e = np.array(errs)
    return {
        "max_error_rad": float(np.abs(e).max()),
        "rms_error_rad": float(np.sqrt(np.mean(e ** 2))),
        "max_error_per_joint_rad": np.abs(e).max(axis=0).tolist(),
        "rms_error_per_joint_rad": np.sqrt(np.mean(e ** 2, axis=0)).tolist(),
        "max_velocity_error_rad_s": float(np.abs(np.array(verrs)).max()),
        "saturated_periods": float(sat),
        "seconds": TRAJECTORY_SECONDS,
    }


def bench_physics(seconds: float = 5.0, object: str = "cube", robot: str = "panda") -> dict[str, float]:
    """Speed of the lockstep simulator (1 kHz physics + JTC executor + joint controller) with ``object``.

    Runs ``seconds`` of simulated time following small sinusoidal joint motions about the home
    pose (the object stays on the tray, so its contacts are active throughout).

    Returns:
        {"realtime_factor": simulated / wall-clock time, "physics_steps_per_s": physics steps per
        wall-clock second, "control_steps_per_s": control periods per wall-clock second,
        "simulated_s": [s], "wall_s": [s]}.
    """
    sim = Simulator(object, robot=robot)
    r = sim.reset()
    q0 = r.q.copy()
    T = sim.config.control_period
    n = max(1, round(seconds / T))
    amp, w = 0.05, 2.0  # [rad], [rad/s]: gentle, the object does not slip

    def gentle(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        wt = w * np.asarray(t, dtype=np.float64)[:, None] * np.ones(7)
        return q0 + amp * (1.0 - np.cos(wt)), amp * w * np.sin(wt), amp * w * w * np.cos(wt)

    ex = executor(sim, trajectory_of(sim, gentle, n * T), allow_nonzero_end=True)
    start = time.perf_counter()
    for _ in range(n):
        sim.follow(ex, sim.substeps)
    wall = time.perf_counter() - start
    simulated = n * T
    return {
        "realtime_factor": simulated / wall,
        "physics_steps_per_s": n * sim.substeps / wall,
        "control_steps_per_s": n / wall,
        "simulated_s": simulated,
        "wall_s": wall,
    }


def main() -> None:
    """Print both benchmarks."""
    print("bench_physics:", bench_physics())
    for mode in TRACKING_MODES:
        print(f"tracking_report ({mode}):", tracking_report(tracking=mode))


if __name__ == "__main__":
    main()
