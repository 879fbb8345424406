"""Where a sweep's episodes run: this process, a local process pool, or Ray tasks.

Every engine runs the same unit, :func:`~cvmpc_ros.evaluation.runner.run_episode_task` (one
episode of an eval config to its goal), and yields the results as they finish, in any order. Ray
is the scheduler on Ray (one ``ray.remote`` task per episode, one CPU each); nothing here
schedules beyond submitting every task and waiting for the next to finish.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from types import TracebackType
from typing import Any

from cvmpc_ros.errors import InputError
from cvmpc_ros.evaluation.metrics import EpisodeResult
from cvmpc_ros.evaluation.runner import EvalConfig, run_episode_task

#: (key, config, episode index, goal)
Task = tuple[Any, EvalConfig, int, list[float]]


class Engine:
    """Runs episode tasks; a context manager (the pool or Ray instance lives inside ``with``)."""

    name = "this process"

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        return None

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Any, int, EpisodeResult]]:
        """Yield (key, episode index, result) for every task as it finishes."""
        for key, cfg, i, goal in tasks:
            yield (key, *run_episode_task(cfg, i, goal))


class PoolEngine(Engine):
    """A local process pool (spawned workers: a forked child of a process that trained with torch
    threads can hang); each worker keeps the controller of the config it ran last."""

    def __init__(self, workers: int):
        self.workers = workers
        self.name = f"a pool of {workers} processes"
        self.pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> PoolEngine:
        self.pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=et is None, cancel_futures=True)
            self.pool = None

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Any, int, EpisodeResult]]:
        assert self.pool is not None, "use the engine inside 'with'"
        futures: dict[Future[tuple[int, EpisodeResult]], Any] = {
            self.pool.submit(run_episode_task, cfg, i, goal): key for key, cfg, i, goal in tasks}
        todo = set(futures)
        while todo:
            done, todo = wait(todo, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=lambda f: id(f)):
                yield (futures[f], *f.result())


class RayEngine(Engine):
    """Every episode a Ray task, on a local Ray instance (``address`` None: started here with
    ``workers`` CPUs, stopped on exit) or on the cluster at ``address`` (its nodes need this
    package installed, as the driver has it)."""

    def __init__(self, workers: int, address: str | None):
        self.workers = workers
        self.address = address
        self.started = False
        self.name = f"Ray ({'a local instance' if address is None else address})"

    def __enter__(self) -> RayEngine:
        try:
            import ray
        except ImportError as exc:
            raise InputError("--ray needs the 'ray' package (pip install -r requirements.txt)") from exc
        import logging

        if not ray.is_initialized():
            try:
                if self.address is None:
                    ray.init(num_cpus=self.workers, include_dashboard=False, logging_level=logging.WARNING,
                             log_to_driver=False)
                else:
                    ray.init(address=self.address, logging_level=logging.WARNING, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise InputError(f"cannot start or reach Ray ({self.address or 'local'}): {exc}") from exc
            self.started = True
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        if self.started:
            import ray

            ray.shutdown()
            self.started = False

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Any, int, EpisodeResult]]:
        import ray

        remote = ray.remote(num_cpus=1)(run_episode_task)
        refs = {remote.remote(cfg, i, goal): key for key, cfg, i, goal in tasks}
        todo = list(refs)
        while todo:
            done, todo = ray.wait(todo, num_returns=1)
            for ref in done:
                yield (refs[ref], *ray.get(ref))


def make_engine(workers: int, *, use_ray: bool = False, ray_address: str | None = None) -> Engine:
    """Ray when asked (``use_ray`` or an address), else a pool of ``workers`` processes (this
    process alone for 1)."""
    if use_ray or ray_address is not None:
        return RayEngine(workers, ray_address)
    if workers > 1:
        return PoolEngine(workers)
    return Engine()
