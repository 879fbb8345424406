"""The operator's buttons as an rclpy client: ``~/mark_slip`` and ``~/object_placed`` of the demonstrator.

``cvmpc mark-slip`` (:mod:`cvmpc_ros.cli.mark_slip`) reads the keyboard; this module owns the node
and the calls. Each press is one call: a lost response is not retried (a second call would be a
second, later mark), so the console waits for the services and for discovery before the first.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from cvmpc_ros.nodes.service_calls import CallFailed, ServiceCaller


class OperatorConsole:
    """Trigger clients of ``services`` (name -> service) on a private node and executor."""

    def __init__(self, node: Any, executor: Any, services: dict[str, str]) -> None:
        from std_srvs.srv import Trigger

        self.calls = ServiceCaller(executor, lambda text: None)
        self.clients = {k: node.create_client(Trigger, v) for k, v in services.items()}

    def wait(self, which: list[str], timeout: float) -> None:
        """Until those services are there (and discovered us).

        Raises:
            CallFailed: naming the missing ones.
        """
        self.calls.wait_ready([self.clients[w] for w in which], timeout, "is the demonstrator running "
                              "with source:=operator?")

    def press(self, which: str, timeout: float = 5.0) -> tuple[bool, str, float]:
        """Call ``which`` once: (success, the response message, round trip [s]).

        Raises:
            CallFailed: no response within ``timeout``.
        """
        from std_srvs.srv import Trigger

        client = self.clients[which]
        t0 = time.monotonic()
        fut = client.call_async(Trigger.Request())
        if not self.calls.spin_until(fut.done, timeout):
            client.remove_pending_request(fut)
            raise CallFailed(f"no response from {client.srv_name} within {timeout:g} s")
        res = fut.result()
        if res is None:
            raise CallFailed(f"{client.srv_name} failed: {fut.exception()}")
        return bool(res.success), str(res.message), time.monotonic() - t0


@contextmanager
def operator_console(services: dict[str, str], name: str = "operator_console") -> Iterator[OperatorConsole]:
    """An :class:`OperatorConsole` on its own rclpy context (ROS_DOMAIN_ID etc. from the environment)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node(name, context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        yield OperatorConsole(node, ex, services)
    finally:
        rclpy.try_shutdown(context=ctx)
