"""Blocking service calls from a node that spins its own executor (the sequencing nodes).

A node that runs a script of calls (the ``demonstrator``) spins a private executor between them;
:class:`ServiceCaller` waits on it with a wall-time limit and calls again when a response is lost
(a server that has not discovered the client's response reader yet drops it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from cvmpc_ros.errors import CvmpcError


class CallFailed(CvmpcError):
    """A required service is missing, did not answer, or answered with failure."""


class ServiceCaller:
    """``spin_until`` / ``call`` / ``trigger`` on ``executor`` (which spins the calling node)."""

    def __init__(self, executor: Any, warn: Callable[[str], None]) -> None:
        self.ex = executor
        self.warn = warn

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Spin (20 ms at a time) until ``cond()`` or ``timeout`` [s] of wall time; whether ``cond()``."""
        t_end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() >= t_end:
                return False
            self.ex.spin_once(timeout_sec=0.02)
        return True

    def call(self, client: Any, request: Any, what: str, timeout: float = 30.0, attempt: float = 5.0) -> Any:
        """Call and wait; ask again after ``attempt`` s without a response, up to ``timeout`` [s].

        Raises:
            CallFailed: no response within ``timeout``, or the call raised.
        """
        t_end = time.monotonic() + timeout
        while True:
            fut = client.call_async(request)
            if self.spin_until(fut.done, min(attempt, t_end - time.monotonic())):
                break
            client.remove_pending_request(fut)
            if time.monotonic() >= t_end:
                raise CallFailed(f"{what}: no response from {client.srv_name} within {timeout:g} s")
            self.warn(f"{what}: no response from {client.srv_name} in {attempt:g} s, calling again")
        res = fut.result()
        if res is None:
            raise CallFailed(f"{what}: {client.srv_name} failed: {fut.exception()}")
        return res

    def trigger(self, client: Any, what: str) -> str:
        """A std_srvs/Trigger call that must succeed; its message.

        Raises:
            CallFailed: as :meth:`call`, or the response says failure (its message).
        """
        from std_srvs.srv import Trigger

        res = self.call(client, Trigger.Request(), what)
        if not res.success:
            raise CallFailed(f"{what} ({client.srv_name}): {res.message}")
        return str(res.message)

    def wait_ready(self, clients: list[Any], timeout: float, hint: str) -> None:
        """Until every client's service is there, then 1 s more for the servers to discover us.

        Raises:
            CallFailed: some are missing after ``timeout`` [s] (named, with ``hint``).
        """
        if not self.spin_until(lambda: all(c.service_is_ready() for c in clients), timeout):
            missing = [c.srv_name for c in clients if not c.service_is_ready()]
            raise CallFailed(f"services not available after {timeout:g} s: {', '.join(missing)} ({hint})")
        self.spin_until(lambda: False, 1.0)  # let the servers discover this node's response readers too


class RecorderClient:
    """The ``recorder`` node's services, called from ``node`` through ``calls``."""

    def __init__(self, node: Any, calls: ServiceCaller, recorder: str = "/recorder") -> None:
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger

        rec = recorder.rstrip("/")
        self.calls, self.warn = calls, calls.warn
        self.start = node.create_client(Trigger, f"{rec}/start_episode")
        self.stop = node.create_client(Trigger, f"{rec}/stop_episode")
        self.mark = node.create_client(Trigger, f"{rec}/mark_slip")
        self.params = node.create_client(SetParameters, f"{rec}/set_parameters")
        self.required = [self.start, self.stop, self.mark]

    def start_episode(self) -> str:
        return self.calls.trigger(self.start, "start episode")

    def stop_episode(self) -> str:
        return self.calls.trigger(self.stop, "stop episode")

    def mark_slip(self) -> bool:
        from std_srvs.srv import Trigger

        return bool(self.calls.call(self.mark, Trigger.Request(), "mark slip").success)

    def set_metadata(self, fields: dict[str, str]) -> None:
        """The bag's ``metadata.*`` for the next episode (nothing if the parameter service is absent)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        if not self.params.service_is_ready():
            return
        req = SetParameters.Request(parameters=[
            Parameter(f"metadata.{k}", Parameter.Type.STRING, v).to_parameter_msg() for k, v in fields.items()])
        bad = [r.reason for r in self.calls.call(self.params, req, "recorder metadata").results if not r.successful]
        if bad:
            self.warn(f"recorder metadata not set: {'; '.join(bad)}")
