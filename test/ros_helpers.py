"""Helpers of the real-DDS integration tests: node subprocesses and an rclpy client in a private domain.

Every test that talks to a node over DDS takes its own ``ROS_DOMAIN_ID`` from :func:`domain_id`
(spread by the pid, so that concurrent pytest processes rarely meet; never the same twice in one
process, so that tests and modules run together never share a domain) and limits discovery to
localhost, both in the node subprocesses (:func:`start_node`) and in this process
(:func:`ros_client`).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cvmpc_ros.nodes.processes import interrupt

_DOMAINS = itertools.count()  # how many domains this process has handed out


def domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..230 that no earlier call in this process returned (up to 230 calls)."""
    return 1 + (os.getpid() * 7 + next(_DOMAINS)) % 230


def start_node(cmd: list[str], domain: int, cwd: Path) -> subprocess.Popen[str]:
    """Starts ``cmd`` in ``domain`` with localhost discovery and unbuffered output (stderr into stdout)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop(proc: subprocess.Popen[str], what: str, tail: int | None = None) -> str:
    """Stops ``proc`` if it still runs (SIGINT, 5 s, then SIGKILL) and prints its output as ``what``
    (the last ``tail`` characters only, if given); returns the whole output."""
    interrupt([proc], timeout=5.0)
    out = ""
    if proc.stdout is not None:
        out = proc.stdout.read()
        if out:
            print(f"{what} output:\n{out if tail is None else out[-tail:]}")
        proc.stdout.close()
    return out


@contextmanager
def ros_client(domain: int, name: str) -> Iterator[tuple[Any, Any]]:
    """An rclpy node ``name`` and a SingleThreadedExecutor spinning it, in their own context in
    ``domain``; ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST in this process meanwhile."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    old = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    try:
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node(name, context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        yield node, ex
    finally:
        if old is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = old
        rclpy.try_shutdown(context=ctx)


def spin_until(ex: Any, cond: Callable[[], bool], timeout: float, what: str,
               procs: Mapping[str, subprocess.Popen[str]] | None = None, period: float = 0.05) -> None:
    """Spins ``ex`` (``period`` at a time) until ``cond()``; asserts meanwhile that every process of
    ``procs`` (named by its key) still runs and that ``timeout`` [s] has not passed."""
    t_end = time.monotonic() + timeout
    while not cond():
        for name, proc in (procs or {}).items():
            assert proc.poll() is None, f"{name} exited with {proc.returncode}"
        assert time.monotonic() < t_end, f"timed out after {timeout} s waiting for {what}"
        ex.spin_once(timeout_sec=period)
