"""The sim_bridge node's parameters and what they build, ROS-free.

:data:`PARAMS` is the table the node (:mod:`sim_bridge.node`) declares its parameters from;
:func:`build_core` turns their values into the robot profile, the MuJoCo simulator and the
:class:`~sim_bridge.bridge.BridgeCore` the node wires to its topics. The node only declares,
wires and converts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cvmpc_ros.robot.config import load_robot_config
from sim_bridge.bridge import BridgeConfig, BridgeCore
from sim_bridge.simulator import Simulator
from sim_bridge.tracking import check_mode

#: (name, default, description[, lo, hi]) of the node's parameters (more in the node's HELP)
PARAMS: tuple[tuple[Any, ...], ...] = (
    ("robot", "panda", "robot profile: a name of config/robots/ or a YAML path"),
    ("arm_prefix", "", "joint name prefix ('': the profile's, panda_ / fr3_)"),
    ("object", "cube", "object name or YAML path"),
    ("start", "center", "'center' or 'left'"),
    ("sync", False, "lockstep mode"),
    ("tracking", "computed_torque", "joint controller: 'computed_torque' or 'franka_pid'"),
    ("interpolate_from_desired_state", True,
     "JTC: splice new trajectories onto the desired state (else the measured one)"),
    ("allow_nonzero_velocity_at_trajectory_end", False, "JTC: accept a last point with velocity"),
    ("cmd_timeout", 0.0, "[s] JTC: hold the measured position this long after the last point (0: off)", 0.0, 1e9),
    ("joint_state_rate", 500.0, "[Hz] /joint_states rate (real time)", 1.0, 1000.0),
    ("marker_rate", 10.0, "[Hz] /sim/markers rate", 0.1, 1000.0),
    ("clock_rate", 100.0, "[Hz] real time: /clock rate, at most joint_state_rate", 1.0, 1000.0),
)


def build_core(values: Mapping[str, Any], wall: float) -> BridgeCore:
    """The bridge core from the node's parameter values (by name, as :data:`PARAMS` declares them):
    the :class:`BridgeConfig` fields, then the tracking mode (checked before the slow simulator is
    built), the robot profile (with ``arm_prefix``), the simulator of ``object``.

    Args:
        values: parameter name -> value, every name of :data:`PARAMS`.
        wall: [s] the wall clock now (monotonic); real time runs from there.

    Raises:
        ConfigError and the loaders' errors: naming the bad parameter or file.
    """
    cfg = BridgeConfig(**{k: values[k] for k in BridgeConfig.__dataclass_fields__ if k in values})
    tracking = str(values["tracking"])
    check_mode(tracking, field="tracking")  # before the (slow) simulator is built
    robot_cfg = load_robot_config(str(values["robot"]), arm_prefix=str(values["arm_prefix"]) or None)
    sim = Simulator(object=str(values["object"]), robot=robot_cfg, tracking=tracking)
    return BridgeCore(sim, cfg, wall=wall)
