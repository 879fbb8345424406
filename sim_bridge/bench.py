"""Benchmarks of the lockstep simulator: physics speed and joint-tracking accuracy.

``python -m sim_bridge.bench`` prints both reports once.
"""

from __future__ import annotations

import time

import numpy as np

from sim_bridge.simulator import Simulator

#: [-] fraction of the datasheet velocity / acceleration limits the test trajectory reaches
LIMIT_FRACTION = 0.8
#: [s] duration of the fast tracking trajectory
TRAJECTORY_SECONDS = 5.0


def fast_trajectory(sim: Simulator, seconds: float = TRAJECTORY_SECONDS,
                    fraction: float = LIMIT_FRACTION) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Commands of a fast joint trajectory from the current start, one per control period.

    Every joint follows ``q0 + A (1 - cos(w t))`` with ``A w = fraction * dq_max`` and
    ``A w^2 = fraction * ddq_max`` (datasheet limits of ``config/panda.yaml``): velocity and
    acceleration peak at ``fraction`` of the limits. Each command is the analytic (q, dq) at the end
    of the period and the acceleration ``(dq_end - dq_start) / T`` (the semi-implicit Euler action).

    Returns:
        A list of (q_des (7,) [rad], dq_des (7,) [rad/s], ddq_des (7,) [rad/s^2]).
    """
    lim = sim.panda_cfg.limits
    vmax = np.array(lim.velocity)
    amax = np.array(lim.acceleration)
    w = amax / vmax  # [rad/s] so that A w = f vmax and A w^2 = f amax
    amp = fraction * vmax / w  # [rad]
    q0 = sim.result().q
    T = sim.config.control_period

    def at(t: float) -> tuple[np.ndarray, np.ndarray]:
        return q0 + amp * (1.0 - np.cos(w * t)), amp * w * np.sin(w * t)

    cmds = []
    for k in range(round(seconds / T)):
        _, dq_a = at(k * T)
        q_b, dq_b = at((k + 1) * T)
        cmds.append((q_b, dq_b, (dq_b - dq_a) / T))
    return cmds


def tracking_report(seed: int = 0, object: str = "cube") -> dict[str, float | list[float]]:
    """Joint-tracking error of the emulated controller on the fast 5 s trajectory.

    The error is measured at the end of every control period, against the commanded q_des.

    Returns:
        {"max_error_rad": max over joints and periods [rad], "rms_error_rad": RMS over both [rad],
        "max_error_per_joint_rad": (7,) list, "rms_error_per_joint_rad": (7,) list,
        "max_velocity_error_rad_s": [rad/s], "saturated_periods": number of periods in which some
        torque hit its limit, "seconds": trajectory length [s]}.
    """
    sim = Simulator(object)
    sim.reset(seed=seed)
    errs, verrs, sat = [], [], 0
    for cmd in fast_trajectory(sim):
        r = sim.step(cmd)
        errs.append(r.q - cmd[0])
        verrs.append(r.dq - cmd[1])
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


def bench_physics(seconds: float = 5.0, object: str = "cube") -> dict[str, float]:
    """Speed of the lockstep simulator (1 kHz physics + joint controller) with ``object``.

    Runs ``seconds`` of simulated time holding the home pose with small sinusoidal joint motions
    (the object stays on the tray, so its contacts are active throughout).

    Returns:
        {"realtime_factor": simulated / wall-clock time, "physics_steps_per_s": physics steps per
        wall-clock second, "control_steps_per_s": control periods per wall-clock second,
        "simulated_s": [s], "wall_s": [s]}.
    """
    sim = Simulator(object)
    r = sim.reset()
    q0 = r.q.copy()
    T = sim.config.control_period
    n = max(1, round(seconds / T))
    amp, w = 0.05, 2.0  # [rad], [rad/s]: gentle, the object does not slip
    cmds = []
    for k in range(n):
        t0, t1 = k * T, (k + 1) * T
        dq0 = amp * w * np.sin(w * t0) * np.ones(7)
        dq1 = amp * w * np.sin(w * t1) * np.ones(7)
        cmds.append((q0 + amp * (1.0 - np.cos(w * t1)), dq1, (dq1 - dq0) / T))
    start = time.perf_counter()
    for cmd in cmds:
        sim.step(cmd)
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
    print("tracking_report:", tracking_report())


if __name__ == "__main__":
    main()
