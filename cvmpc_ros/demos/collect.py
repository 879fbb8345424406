"""``cvmpc collect``'s engine: run the demonstrator to random goals, one MCAP bag per episode.

The bags have the recorder node's format (:mod:`cvmpc_ros.bags.format`), so simulated and real
demonstrations go through the same labeling. Stamps are simulated time: episode ``i`` starts at
``i * 1000 s`` so stamps never repeat across a collection.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvmpc_ros.bags.format import EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS


@dataclass(frozen=True)
class CollectConfig:
    output_dir: Path
    episodes: int = 50
    object: str = "cube"
    start: str = "center"
    seed: int = 0
    controller: str = "mpc-friction"
    mu: float | None = None  #: the demonstrator's nominal mu (None: the object's true mu)
    mu_max: float | None = None  #: if set: nominal mu drawn per episode uniformly in [mu, mu_max]
    time_limit: float = 8.0  #: [s]
    workers: int = 1
    prefix: str = "episode"
    tracking: str | None = None  #: the simulated arm's joint tracking (None: config/sim.yaml's)
    robot: str = "panda"  #: robot profile: a name of config/robots/ or a YAML path


@dataclass(frozen=True)
class CollectedEpisode:
    index: int
    path: Path
    success: bool
    failure: str
    slip_m: float
    mu_nominal: float
    n_steps: int


_W: dict[str, object] = {}


def _init(cfg: CollectConfig) -> None:
    import torch

    from cvmpc_ros.objects import load_object
    from cvmpc_ros.robot.model import build_robot_model
    from sim_bridge.simulator import Simulator

    torch.set_num_threads(1)
    _W["cfg"] = cfg
    _W["obj"] = load_object(cfg.object)
    _W["robot"] = robot = build_robot_model(cfg.robot)
    _W["sim"] = Simulator(_W["obj"], robot=robot.config, tracking=cfg.tracking)  # type: ignore[arg-type]
    _W["ctrl"] = {}


def _episode(job: tuple[int, list[float], float]) -> CollectedEpisode:
    from cvmpc_ros.bags import messages as M
    from cvmpc_ros.bags.writer import BagWriter
    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.evaluation.episode import StepRecord, run_episode
    from cvmpc_ros.rotations import rotation_to_quat_wxyz

    i, goal, mu = job
    cfg: CollectConfig = _W["cfg"]  # type: ignore[assignment]
    cache: dict[float, object] = _W["ctrl"]  # type: ignore[assignment]
    if mu not in cache:
        cache[mu] = make_controller(cfg.controller, _W["obj"], mu=mu, panda=_W["robot"])  # type: ignore[arg-type]
    ctrl = cache[mu]
    names = list(ctrl.panda.config.joint_names)  # type: ignore[attr-defined]
    dt = ctrl.dt  # type: ignore[attr-defined]
    base = i * 1000 * 10**9
    path = cfg.output_dir / f"{cfg.prefix}_{i:04d}.mcap"
    meta = {"object": cfg.object, "seed": str(cfg.seed), "start": cfg.start, "goal": str(goal),
            "source": "sim", "controller": cfg.controller, "mu_nominal": str(mu), "robot": cfg.robot}
    n = 0
    with BagWriter(path, episode=meta, flush_period=5.0) as w:

        def put(topic: str, msg: object, t_ns: int) -> None:
            w.write_msg(topic, TOPICS[topic], msg, t_ns)

        put(EVENT_TOPIC, M.header(base, EVENT_START), base)
        gp = M.pose_stamped(base, "world", np.array(goal), np.array([1.0, 0, 0, 0]))
        put("/goal_pose", gp, base)

        def on_step(r: StepRecord) -> None:
            nonlocal n
            n += 1
            res, tk = r.result, r.tick
            t_cmd = base + round((res.time - dt) * 1e9)  # the message is sent at the period's start
            t = base + round(res.time * 1e9)
            if tk is not None:
                tr = tk.trajectory
                # stamps relative to the robot clock of the message (its period's start is t_cmd)
                stamp = t_cmd + round((tr.stamp - r.time) * 1e9)
                put("/joint_command", M.joint_command(stamp, names, tr.times, tr.positions, tr.velocities,
                                                      tr.accelerations), t_cmd)
                # the commanded tray state: the message's newest knot, stamped with its own time
                t_knot = t_cmd + round((tk.t_knot - r.time) * 1e9)
                put("/tray/pose", M.pose_stamped(t_knot, "world", tk.p, rotation_to_quat_wxyz(tk.R)), t_cmd)
                put("/tray/twist", M.twist_stamped(t_knot, "world", tk.v, tk.w), t_cmd)
                put("/tray/accel", M.accel_stamped(t_knot, "world", tk.a, tk.alpha), t_cmd)
            put("/joint_states", M.joint_state(t, names, res.q, res.dq, res.tau), t)
            put("/sim/tray_pose", M.pose_stamped(t, "world", res.tray_pos, res.tray_quat), t)
            put("/sim/object_pose", M.pose_stamped(t, "tray", res.object_pos, res.object_quat), t)
            put("/sim/slip", M.float64(res.slip), t)

        res = run_episode(ctrl, _W["sim"], _W["obj"], np.array(goal), start=cfg.start,  # type: ignore[arg-type]
                          seed=cfg.seed * 100_003 + i, time_limit=cfg.time_limit, on_step=on_step)
        t_end = base + round(n * dt * 1e9)
        put(EVENT_TOPIC, M.header(t_end, EVENT_STOP), t_end)
    return CollectedEpisode(index=i, path=path, success=res.success, failure=res.failure, slip_m=res.slip_m,
                            mu_nominal=mu, n_steps=n)


def plan(cfg: CollectConfig) -> list[tuple[int, list[float], float]]:
    """(index, goal, nominal mu) per episode, from the seed alone."""
    from cvmpc_ros.evaluation.runner import EvalConfig, episode_goals
    from cvmpc_ros.objects import load_object

    goals = episode_goals(EvalConfig(controller=cfg.controller, object=cfg.object, episodes=cfg.episodes,
                                     seed=cfg.seed, start=cfg.start, robot=cfg.robot))
    mu0 = cfg.mu if cfg.mu is not None else load_object(cfg.object).mu
    rng = np.random.default_rng([cfg.seed, 7])
    mus = rng.uniform(mu0, cfg.mu_max, cfg.episodes) if cfg.mu_max is not None else np.full(cfg.episodes, mu0)
    return [(i, g.tolist(), round(float(m), 3)) for i, (g, m) in enumerate(zip(goals, mus, strict=True))]


def collect(cfg: CollectConfig) -> Iterator[CollectedEpisode]:
    """Run every episode, yielding each as it finishes."""
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    jobs = plan(cfg)
    if cfg.workers <= 1:
        _init(cfg)
        for j in jobs:
            yield _episode(j)
        return
    with ProcessPoolExecutor(min(cfg.workers, os.cpu_count() or 1), initializer=_init, initargs=(cfg,)) as pool:
        yield from pool.map(_episode, jobs)


def run_collect(cfg: CollectConfig, progress: Callable[[CollectedEpisode], None] | None = None
                ) -> list[CollectedEpisode]:
    out = []
    for ep in collect(cfg):
        out.append(ep)
        if progress is not None:
            progress(ep)
    return out
