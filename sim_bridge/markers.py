"""What ``sim_bridge`` shows in RViz: the tray, the object on it and the goal (ROS-free)."""

from __future__ import annotations

import numpy as np

from cvmpc_ros.objects import ObjectSpec
from cvmpc_ros.rotations import quat_wxyz_to_rotation, rotation_to_quat_wxyz
from sim_bridge.simulator import StepResult

TRAY_ID, OBJECT_ID, GOAL_ID = 0, 1, 2
GOAL_DIAMETER = 0.04  #: [m] the goal marker: a sphere of the 2 cm success radius

#: (id, shape, centre (3,) [m], quaternion w-x-y-z, full extents (3,) [m], rgba)
Marker = tuple[int, str, np.ndarray, np.ndarray, np.ndarray, tuple[float, float, float, float]]


def scene_markers(res: StepResult, tray_size: tuple[float, float, float], obj: ObjectSpec,
                  goal: np.ndarray | None) -> list[Marker]:
    """Markers of the tray plate, the object (world pose = tray pose * object pose in the tray)
    and, when set, the goal position (3,) [m], all in the world frame."""
    R_t = quat_wxyz_to_rotation(*res.tray_quat)
    size_t = np.asarray(tray_size, dtype=np.float64)
    plate_centre = res.tray_pos + R_t @ np.array([0.0, 0.0, -size_t[2] / 2.0])  # the frame is on the top face
    R_o = R_t @ quat_wxyz_to_rotation(*res.object_quat)
    obj_origin = res.tray_pos + R_t @ res.object_pos
    obj_centre = obj_origin + R_o @ np.array([0.0, 0.0, obj.height / 2.0])  # {B} is at the bottom face
    out: list[Marker] = [
        (TRAY_ID, "box", plate_centre, np.asarray(res.tray_quat, dtype=np.float64), size_t, (0.6, 0.6, 0.65, 1.0)),
        (OBJECT_ID, "box" if obj.shape == "box" else "cylinder", obj_centre, rotation_to_quat_wxyz(R_o),
         np.asarray(obj.size, dtype=np.float64), (0.85, 0.35, 0.1, 1.0)),
    ]
    if goal is not None:
        out.append((GOAL_ID, "sphere", np.asarray(goal, dtype=np.float64), np.array([1.0, 0.0, 0.0, 0.0]),
                    np.full(3, GOAL_DIAMETER), (0.1, 0.8, 0.2, 0.6)))
    return out
