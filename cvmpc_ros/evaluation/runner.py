"""``cvmpc eval``'s engine: goals from a seed, episodes over worker processes, a summary.

Two modes: episodes (each goal from the start configuration after a reset: :func:`evaluate`) and
goal sequences (``cvmpc eval --sequence M``: :func:`evaluate_sequences`), goals one after another
from one reset, each from wherever the previous one ended
(:func:`~cvmpc_ros.evaluation.sequence.run_goal_sequence`), to find the states a controller gets
trapped in that never occur from the start configuration. Both run on the same workers."""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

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


#: episode i's MPC noise seed is ``seed * SEED_STRIDE + i``, goal sequence k's seed (goals and noise)
#: ``seed * SEED_STRIDE + k``: distinct for every (seed >= 0, i or k < SEED_STRIDE)
SEED_STRIDE = 100_003


def node_bounds(robot: Any) -> Any:
    """The motion bounds the controller node runs with by default — those of config/controller.yaml
    (its box margin, table height and clearance, cost weight, collision file) — for a robot model
    (:func:`~cvmpc_ros.control.motion_bounds.bounds_costs` gives the cost terms they add)."""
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


def _init_worker(cfg: EvalConfig, threads: int, report: Any = None) -> None:
    """Build this process's controller, simulator, object and motion bounds for ``cfg``;
    ``report``: a queue the worker puts its progress on (goal sequences), or None."""
    import torch

    from cvmpc_ros.control.factory import make_controller
    from cvmpc_ros.control.motion_bounds import bounds_costs
    from cvmpc_ros.objects import load_object
    from cvmpc_ros.robot.model import build_robot_model
    from sim_bridge.simulator import Simulator

    torch.set_num_threads(threads)
    obj = load_object(cfg.object)
    robot = build_robot_model(cfg.robot)
    _WORKER["obj"] = obj
    bounds = node_bounds(robot) if cfg.motion_bounds else None
    _WORKER["ctrl"] = make_controller(cfg.controller, obj, mu=cfg.mu, model=cfg.model, lam=cfg.lam,
                                      members=cfg.members, weight=cfg.weight, device=cfg.device, panda=robot,
                                      extra_costs=bounds_costs(bounds, device=cfg.device))  # as the node does
    _WORKER["sim"] = Simulator(obj, robot=robot.config, tracking=cfg.tracking)
    _WORKER["bounds"] = bounds
    _WORKER["cfg"] = cfg
    _WORKER["report"] = report


def _run_one(args: tuple[int, list[float]]) -> tuple[int, EpisodeResult]:
    from cvmpc_ros.evaluation.episode import run_episode

    i, goal = args
    cfg: EvalConfig = _WORKER["cfg"]  # type: ignore[assignment]
    res = run_episode(_WORKER["ctrl"], _WORKER["sim"], _WORKER["obj"], np.array(goal),  # type: ignore[arg-type]
                      start=cfg.start, seed=cfg.seed * SEED_STRIDE + i, time_limit=cfg.time_limit,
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


_J = TypeVar("_J")
_R = TypeVar("_R")


def _on_workers(cfg: EvalConfig, fn: Callable[[_J], _R], jobs: Iterable[_J], report: Any = None) -> Iterator[_R]:
    """``fn`` of each job, in job order, on ``cfg.workers`` processes (1: this one), each set up by
    :func:`_init_worker` (``report``: its progress queue)."""
    if cfg.workers <= 1:
        _init_worker(cfg, threads=1, report=report)  # small batches: one thread is fastest (cvmpc bench)
        for job in jobs:
            yield fn(job)
        return
    with ProcessPoolExecutor(cfg.workers, initializer=_init_worker, initargs=(cfg, 1, report)) as pool:
        yield from pool.map(fn, jobs)


def iter_episodes(cfg: EvalConfig) -> Iterator[tuple[int, EpisodeResult]]:
    """Yield (index, result) as episodes finish (any order with several workers)."""
    goals = [g.tolist() for g in episode_goals(cfg)]
    yield from _on_workers(cfg, _run_one, list(enumerate(goals)))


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


def eval_summary(cfg: EvalConfig, episodes: list[EpisodeResult], *, sequence_length: int | None = None
                 ) -> dict[str, object]:
    """The JSON of ``cvmpc eval --json``: the settings, :func:`summarize` of ``episodes`` (in
    episode order) and every episode.

    ``sequence_length`` M (``cvmpc eval --sequence M``): ``episodes`` are the goals of the
    sequences of :func:`sequence_jobs`, in order; the settings gain ``sequence_length`` and each
    episode its ``sequence`` (k) and ``index`` (its position in sequence k)."""
    summary: dict[str, object] = {
        "controller": cfg.controller, "object": cfg.object, "seed": cfg.seed, "start": cfg.start,
        "mu_nominal": cfg.mu, "time_limit_s": cfg.time_limit, "model": cfg.model, "lam": cfg.lam,
        "members": cfg.members, "weight": cfg.weight, "tracking": tracking_mode(cfg), "robot": cfg.robot,
        "motion_bounds": cfg.motion_bounds,
    }
    if sequence_length is not None:
        summary["sequence_length"] = sequence_length
    summary.update(summarize(episodes))
    records = [e.to_json() for e in episodes]
    if sequence_length is not None:
        for n, rec in enumerate(records):  # every sequence but the last has M goals
            rec["sequence"], rec["index"] = divmod(n, sequence_length)
    summary["episodes"] = records
    return summary


# --- goal sequences (cvmpc eval --sequence M) ----------------------------------------------------

def sequence_seed(seed: int, k: int) -> int:
    """The seed of goal sequence ``k`` of ``cvmpc eval --seed SEED --sequence M``:
    ``seed * SEED_STRIDE + k``. It draws the sequence's goals
    (:func:`~cvmpc_ros.evaluation.sequence.sequence_goals`) and seeds the MPC noise at each of its
    goals (as ``run_episode``'s seed does)."""
    if seed < 0 or not 0 <= k < SEED_STRIDE:
        raise ValueError(f"sequence_seed: seed {seed} must be >= 0 and k {k} in [0, {SEED_STRIDE})")
    return seed * SEED_STRIDE + k


def sequence_jobs(cfg: EvalConfig, length: int) -> list[tuple[int, int, list[list[float]]]]:
    """The goal sequences of ``cfg.episodes`` goals in sequences of ``length``: ceil(episodes /
    length) of them, the last shorter where ``length`` does not divide ``cfg.episodes``; sequence
    k as (k, its :func:`sequence_seed`, its goals: ``sequence_goals(n_k, seed_k)`` from
    ``cfg.start``, the first at least the box's min_distance from the tray there, each next one that
    far from the one before). A shorter last sequence is the start of the full one."""
    from cvmpc_ros.evaluation.sequence import sequence_goals

    if length < 1:
        raise ValueError(f"sequence_jobs: length {length} must be >= 1")
    jobs = []
    for k in range(math.ceil(cfg.episodes / length)):
        n = min(length, cfg.episodes - k * length)
        s = sequence_seed(cfg.seed, k)
        jobs.append((k, s, [g.tolist() for g in sequence_goals(n, s, cfg.start, cfg.robot)]))
    return jobs


def _run_sequence(job: tuple[int, int, list[list[float]], bool]) -> tuple[int, list[EpisodeResult]]:
    """Goal sequence ``k`` (from :func:`sequence_jobs`, and whether to keep its goals' traces)
    after one reset; each goal's result without its trace goes on the worker's report queue."""
    import numpy as np

    from cvmpc_ros.evaluation.sequence import run_goal_sequence

    k, seed, goals, keep_trace = job
    cfg: EvalConfig = _WORKER["cfg"]  # type: ignore[assignment]
    report: Any = _WORKER.get("report")

    def on_goal(j: int, r: EpisodeResult) -> None:
        if report is not None:
            report.put((k, j, dataclasses.replace(r, trace={})))

    res = run_goal_sequence(_WORKER["ctrl"], _WORKER["sim"], _WORKER["obj"],  # type: ignore[arg-type]
                            [np.array(g) for g in goals], start=cfg.start, seed=seed,
                            time_limit_per_goal=cfg.time_limit, keep_trace=keep_trace,
                            bounds=_WORKER["bounds"], on_goal=on_goal)  # type: ignore[arg-type]
    return k, res


def _relay(report: Any, progress: Callable[[int, int, EpisodeResult], None], errors: list[BaseException]) -> None:
    """Call ``progress`` on each item of ``report`` until a None; it reads on after an error in
    ``progress`` (kept in ``errors``), so that no worker blocks on a full queue."""
    while (item := report.get()) is not None:
        if not errors:
            try:
                progress(*item)
            except BaseException as exc:  # re-raised by the caller
                errors.append(exc)


def evaluate_sequences(cfg: EvalConfig, length: int,
                       progress: Callable[[int, int, EpisodeResult], None] | None = None
                       ) -> tuple[dict[str, object], list[EpisodeResult]]:
    """``cvmpc eval --sequence LENGTH``: the goal sequences of :func:`sequence_jobs`, each after one
    reset, spread over ``cfg.workers`` processes like the episodes of :func:`evaluate`; each goal
    judged as an episode (:func:`~cvmpc_ros.evaluation.sequence.run_goal_sequence`, its time limit
    ``cfg.time_limit``, the motion bounds as in :func:`evaluate`). ``progress(k, j, result)`` as
    goal j of sequence k is over (from a thread of this process; any order of the sequences).
    Returns the JSON-ready summary (:func:`eval_summary`) and the goals' results, sequence by
    sequence; the first ``cfg.trace_episodes`` keep their traces."""
    import multiprocessing

    jobs = [(k, s, goals, k * length < cfg.trace_episodes) for k, s, goals in sequence_jobs(cfg, length)]
    report = relay = None
    errors: list[BaseException] = []
    if progress is not None:
        report = multiprocessing.get_context().Queue()  # the pool's context: its workers inherit it
        relay = threading.Thread(target=_relay, args=(report, progress, errors), name="eval-sequence-progress",
                                 daemon=True)
        relay.start()
    try:
        results = dict(_on_workers(cfg, _run_sequence, jobs, report))
    finally:
        _WORKER["report"] = None
        if report is not None and relay is not None:
            report.put(None)  # after every worker's own puts: the pool has shut down
            relay.join()
    if errors:
        raise errors[0]
    episodes = [r for k in sorted(results) for r in results[k]]
    for n, r in enumerate(episodes):
        if n >= cfg.trace_episodes:
            r.trace = {}
    return eval_summary(cfg, episodes, sequence_length=length), episodes
