"""Declaring a node's parameters from a table: (name, default, description[, lo, hi]) per row."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: one parameter: name, default (its type is the parameter's), description, optionally the range of a float
ParamRow = tuple[Any, ...]


def declare_parameters(node: Any, rows: Sequence[ParamRow]) -> dict[str, Any]:
    """Declare each row's parameter on ``node`` (an ``rclpy.node.Node``; a row with ``lo, hi`` gets
    that floating-point range, which rclpy enforces) and return their values by name.

    Raises:
        rclpy.exceptions.ParameterException: a value of the wrong type or outside its range.
    """
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

    values = {}
    for name, default, text, *bounds in rows:
        d = ParameterDescriptor(description=text)
        if bounds:
            d.floating_point_range = [FloatingPointRange(from_value=bounds[0], to_value=bounds[1])]
        values[name] = node.declare_parameter(name, default, d).value
    return values
