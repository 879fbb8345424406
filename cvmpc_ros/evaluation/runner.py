"""``cvmpc eval``'s engine: goals from a seed, episodes over worker processes, a summary."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from cvmpc_ros.evaluation.metrics import EpisodeResult, distribution, min_time_rest_to_rest, summarize


@dataclass(frozen=True)
class EvalConfig:
    controller: str
    object: str  #: name or YAML path
    episodes: int = 60
    seed: int = 0
    start: str = "center"  #: 'center' or 'left'
    time_limit: float = 8.0  #: [s] per episode
    mu: float | None = None  #: the controller's nominal mu (None: the object's)
    workers: int = 1
    trace_episodes: int = 4  #: keep time series of the first few (for --plot)
    device: str = "cpu"
    model: str | None = None  #: CV-MPC controllers: model path (None: the config's / shipped default)
    lam: float | None = None  #: CV-MPC controllers: pessimism lambda override
    members: int | None = None  #: CV-MPC controllers: K override
    weight: float | None = None  #: CV-MPC controllers: value-term weight override
    tracking: str | None = None  #: the simulated arm's joint tracking (None: config/sim.yaml's)
    robot: str = "panda"  #: robot profile: a name of config/robots/ or a YAML path
    #: the controller node's motion bounds (config/controller.yaml's box margin and table): every
    #: sent knot checked, the braking tail kept within them — as the ROS controller runs; False: none
    motion_bounds: bool = True


def node_bounds(robot: Any) -> Any:
    """The motion bounds the controller node runs with by default — those of config/controller.yaml
    (its box margin, table height and clearance, collision file) — for a robot model."""
    from cvmpc_ros.control.assembly import ControllerNodeConfig
    from cvmpc_ros.control.motion_bounds import MotionBounds
    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.robot.collision_spheres import load_spheres

    node = ControllerNodeConfig.from_params_file()
    return MotionBounds(node.bounds_config(), robot, load_spheres(node.collision or None), load_workspace())


def start_position(start: str = "center", robot: str = "panda") -> np.ndarray:
    """(3,) [m] the tray's position at the start configuration ``start`` of the profile ``robot``
    (the kinematic model's)."""
    import torch

    from cvmpc_ros.robot.kinematics import TrayKinematics
    from cvmpc_ros.robot.model import build_robot_model

    panda = build_robot_model(robot)
    q0 = torch.tensor(panda.config.home_q(start))
    return TrayKinematics(panda, dtype=torch.float64).pose(q0)[0].numpy()  # type: ignore[no-any-return]


def episode_goals(cfg: EvalConfig) -> list[np.ndarray]:
    """The episode goals: uniform in the workspace box, from ``cfg.seed`` alone."""
    from cvmpc_ros.control.workspace import load_workspace

    start_p = start_position(cfg.start, cfg.robot)
    ws = load_workspace()
    rng = np.random.default_rng(cfg.seed)
    return [ws.sample(rng, start_p, cfg.start) for _ in range(cfg.episodes)]


def summary_distribution(summary: dict[str, Any]) -> dict[str, float]:
    """The ``distribution`` of an eval JSON (:func:`~cvmpc_ros.evaluation.metrics.distribution`);
    for a JSON written before it existed, computed from its episodes, their ``t_min_s`` from the
    goal, the tray at the ``start`` configuration (kinematic model) and the ``object``'s mu."""
    d = summary.get("distribution")
    if isinstance(d, dict):
        return {str(k): float(v) for k, v in d.items()}
    from cvmpc_ros.objects import load_object
    from sim_bridge.scene import load_physics_config

    episodes = [EpisodeResult.from_json(e) for e in summary["episodes"]]
    if any(math.isnan(e.t_min_s) for e in episodes):
        p0 = start_position(str(summary.get("start", "center")), str(summary.get("robot", "panda")))
        a_max = load_object(str(summary["object"])).mu * load_physics_config().gravity
        for e in episodes:
            if math.isnan(e.t_min_s):
                e.t_min_s = min_time_rest_to_rest(float(np.linalg.norm(np.asarray(e.goal) - p0)), a_max)
    return distribution(episodes)


_WORKER: dict[str, object] = {}


def _init_worker(cfg: EvalConfig, threads: int) -> None:
    import torch

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.objects import load_object
    from cvmpc_ros.robot.model import build_robot_model
    from sim_bridge.simulator import Simulator

    torch.set_num_threads(threads)
    obj = load_object(cfg.object)
    robot = build_robot_model(cfg.robot)
    _WORKER["obj"] = obj
    _WORKER["ctrl"] = make_controller(cfg.controller, obj, mu=cfg.mu, model=cfg.model, lam=cfg.lam,
                                      members=cfg.members, weight=cfg.weight, device=cfg.device, panda=robot)
    _WORKER["sim"] = Simulator(obj, robot=robot.config, tracking=cfg.tracking)
    _WORKER["bounds"] = node_bounds(robot) if cfg.motion_bounds else None
    _WORKER["cfg"] = cfg


def _run_one(args: tuple[int, list[float]]) -> tuple[int, EpisodeResult]:
    from cvmpc_ros.evaluation.episode import run_episode

    i, goal = args
    cfg: EvalConfig = _WORKER["cfg"]  # type: ignore[assignment]
    res = run_episode(_WORKER["ctrl"], _WORKER["sim"], _WORKER["obj"], np.array(goal),  # type: ignore[arg-type]
                      start=cfg.start, seed=cfg.seed * 100_003 + i, time_limit=cfg.time_limit,
                      keep_trace=i < cfg.trace_episodes, bounds=_WORKER["bounds"])  # type: ignore[arg-type]
    return i, res


def run_episode_task(cfg: EvalConfig, i: int, goal: list[float]) -> tuple[int, EpisodeResult]:
    """Episode ``i`` of ``cfg`` (to ``goal``) in this process: the unit of work of a pool or a Ray task.
    The controller, simulator and object are built for ``cfg`` on the first call and kept for the
    next calls with the same ``cfg``; an episode's result does not depend on what ran before it."""
    if _WORKER.get("cfg") != cfg:
        _init_worker(cfg, threads=1)
    return _run_one((i, goal))


def tracking_mode(cfg: EvalConfig) -> str:
    """The tracking mode the episodes ran with."""
    if cfg.tracking is not None:
        return cfg.tracking
    from sim_bridge.tracking import load_tracking_config

    return load_tracking_config().mode


def iter_episodes(cfg: EvalConfig) -> Iterator[tuple[int, EpisodeResult]]:
    """Yield (index, result) as episodes finish (any order with several workers)."""
    goals = [g.tolist() for g in episode_goals(cfg)]
    jobs = list(enumerate(goals))
    if cfg.workers <= 1:
        _init_worker(cfg, threads=1)  # small batches: one thread is fastest (cvmpc bench)
        for job in jobs:
            yield _run_one(job)
        return
    with ProcessPoolExecutor(cfg.workers, initializer=_init_worker, initargs=(cfg, 1)) as pool:
        yield from pool.map(_run_one, jobs)


def evaluate(cfg: EvalConfig, progress: Callable[[int, EpisodeResult], None] | None = None
             ) -> tuple[dict[str, object], list[EpisodeResult]]:
    """Run every episode; returns the JSON-ready summary and the per-episode results in order."""
    results: dict[int, EpisodeResult] = {}
    for i, r in iter_episodes(cfg):
        results[i] = r
        if progress is not None:
            progress(i, r)
    episodes = [results[i] for i in sorted(results)]
    return eval_summary(cfg, episodes), episodes


def eval_summary(cfg: EvalConfig, episodes: list[EpisodeResult]) -> dict[str, object]:
    """The JSON of ``cvmpc eval --json``: the settings, :func:`summarize` of ``episodes`` (in
    episode order) and every episode."""
    summary: dict[str, object] = {
        "controller": cfg.controller, "object": cfg.object, "seed": cfg.seed, "start": cfg.start,
        "mu_nominal": cfg.mu, "time_limit_s": cfg.time_limit, "model": cfg.model, "lam": cfg.lam,
        "members": cfg.members, "weight": cfg.weight, "tracking": tracking_mode(cfg), "robot": cfg.robot,
        "motion_bounds": cfg.motion_bounds,
    }
    summary.update(summarize(episodes))
    summary["episodes"] = [e.to_json() for e in episodes]
    return summary
