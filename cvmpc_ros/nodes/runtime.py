"""Running one rclpy node as a process: the part every node executable shares."""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable
from typing import Any

from cvmpc_ros.errors import CvmpcError


def spin_node(name: str, make_node: Callable[[], Any], ros_argv: list[str],
              on_exit: Callable[[Any], None] | None = None) -> int:
    """``rclpy.init(ros_argv)``, build the node, spin it until Ctrl-C or an external shutdown.

    After the node is built, everything allocated so far (modules, models, the warm-up) is moved
    out of the garbage collector's reach (``gc.freeze``): the periodic full collections then scan
    only what the loop allocates, instead of pausing a 50 Hz loop for milliseconds.

    A :class:`CvmpcError` (bad parameter, unknown object, ...) while building or spinning is one
    line on stderr, prefixed with ``name``, and exit code 2 (as every bad input of the ``cvmpc``
    tools). ``on_exit(node)`` runs before the node
    is destroyed (e.g. the recorder closes its open bag); the context is always shut down.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=ros_argv)
    node = None
    try:
        node = make_node()
        gc.collect()
        gc.freeze()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (CvmpcError, ParameterException) as exc:  # a bad parameter (range, type) is bad input too
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
