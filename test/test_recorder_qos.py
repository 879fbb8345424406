"""The recorder's subscription QoS parameter, without a ROS graph."""

from __future__ import annotations

import pytest
from rclpy.qos import ReliabilityPolicy

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.nodes.recorder_node import recording_qos


def test_reliability_choices_and_a_clear_error() -> None:
    assert recording_qos("reliable").reliability == ReliabilityPolicy.RELIABLE
    be = recording_qos("best_effort")
    assert be.reliability == ReliabilityPolicy.BEST_EFFORT and be.depth == 100
    with pytest.raises(ConfigError, match="reliability must be one of reliable, best_effort"):
        recording_qos("sometimes")
