"""The Panda + tray description (``config/panda.yaml``) as frozen, typed dataclasses."""

from __future__ import annotations

import site
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvmpc_ros.errors import ConfigError, NotFoundError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.yamlio import Fields, load_yaml

NQ = 7


@dataclass(frozen=True)
class TrayConfig:
    """The tray plate, rigidly fixed to ``parent_frame``."""

    parent_frame: str
    xyz: tuple[float, float, float]  #: [m] tray-surface centre in the parent frame
    rotation: tuple[tuple[float, ...], ...]  #: parent <- tray rotation, 3x3 rows
    size: tuple[float, float, float]  #: [m] full extents (x, y, thickness)
    mass: float  #: [kg]

    def rotation_matrix(self) -> np.ndarray:
        """(3, 3) float64 rotation parent <- tray."""
        return np.array(self.rotation, dtype=np.float64)


@dataclass(frozen=True)
class JointLimits:
    """Franka datasheet limits, one entry per joint (nq = 7)."""

    velocity: tuple[float, ...]  #: [rad/s]
    acceleration: tuple[float, ...]  #: [rad/s^2]
    jerk: tuple[float, ...]  #: [rad/s^3]
    torque: tuple[float, ...]  #: [N m]
    cartesian_linear_velocity: float  #: [m/s]
    cartesian_linear_acceleration: float  #: [m/s^2]
    cartesian_angular_velocity: float  #: [rad/s]


@dataclass(frozen=True)
class PandaConfig:
    """Everything about the robot that kinematics, simulator and controllers share."""

    urdf: Path  #: resolved URDF path
    joint_names: tuple[str, ...]
    locked_joints: tuple[tuple[str, float], ...]  #: (name, value [m])
    tray: TrayConfig
    limits: JointLimits
    home: tuple[tuple[str, tuple[float, ...]], ...]  #: (name, q [rad])
    source: Path | None = None  #: the YAML file it came from

    def home_q(self, name: str) -> np.ndarray:
        """(nq,) start configuration ``name`` ('center', 'left', ...)."""
        homes = dict(self.home)
        if name not in homes:
            raise ConfigError(
                f"unknown start '{name}'; available: {', '.join(homes)}", path=self.source, field="home"
            )
        return np.array(homes[name], dtype=np.float64)


def default_urdf() -> Path:
    """The Panda URDF shipped by the PyPI package ``example-robot-data`` (cmeel prefix)."""
    rel = Path("share/example-robot-data/robots/panda_description/urdf/panda.urdf")
    roots = [Path(p) / "cmeel.prefix" for p in (*site.getsitepackages(), *sys.path) if p]
    roots.append(Path("/opt/ros/jazzy"))  # a ROS install of example-robot-data
    for root in roots:
        if (root / rel).is_file():
            return root / rel
    raise NotFoundError("urdf", f"{rel} (pip install example-robot-data)")


def load_panda_config(path: str | Path | None = None) -> PandaConfig:
    """Read ``config/panda.yaml`` (or ``path``) into a :class:`PandaConfig`.

    Raises:
        ConfigError: naming the field and the file for any invalid value, or a URDF path that
            does not exist.
    """
    p = Path(path) if path is not None else config_dir() / "panda.yaml"
    f = Fields(load_yaml(p), p)
    robot = f.sub("robot")
    urdf_s = robot.str("urdf", "")
    if urdf_s:
        urdf = Path(urdf_s)
        if not urdf.is_absolute():
            urdf = (p.parent / urdf).resolve()
        if not urdf.is_file():
            raise ConfigError(f"URDF file does not exist: {urdf}", path=p, field="robot.urdf")
    else:
        urdf = default_urdf()
    names = robot.raw("joint_names")
    if not isinstance(names, list) or len(names) != NQ or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"expected {NQ} joint names", path=p, field="robot.joint_names")
    locked_raw = robot.raw("locked_joints", {})
    if not isinstance(locked_raw, dict):
        raise ConfigError("expected a mapping name: value", path=p, field="robot.locked_joints")
    locked = tuple(
        (str(k), Fields(locked_raw, p, "robot.locked_joints.").float(str(k))) for k in locked_raw
    )

    t = f.sub("tray")
    rot_raw = t.raw("rotation")
    try:
        rot = np.array(rot_raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError("expected a 3x3 matrix", path=p, field="tray.rotation") from exc
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
        raise ConfigError("expected a proper 3x3 rotation matrix", path=p, field="tray.rotation")
    xyz = t.floats("xyz", length=3)
    size = t.floats("size", length=3, gt=0.0)
    tray = TrayConfig(
        parent_frame=t.str("parent_frame"),
        xyz=(xyz[0], xyz[1], xyz[2]),
        rotation=tuple(tuple(float(x) for x in row) for row in rot),
        size=(size[0], size[1], size[2]),
        mass=t.float("mass", gt=0.0),
    )

    lim = f.sub("limits")
    limits = JointLimits(
        velocity=lim.floats("velocity", length=NQ, gt=0.0),
        acceleration=lim.floats("acceleration", length=NQ, gt=0.0),
        jerk=lim.floats("jerk", length=NQ, gt=0.0),
        torque=lim.floats("torque", length=NQ, gt=0.0),
        cartesian_linear_velocity=lim.float("cartesian_linear_velocity", gt=0.0),
        cartesian_linear_acceleration=lim.float("cartesian_linear_acceleration", gt=0.0),
        cartesian_angular_velocity=lim.float("cartesian_angular_velocity", gt=0.0),
    )
    home_f = f.sub("home")
    home = tuple((str(k), home_f.floats(str(k), length=NQ)) for k in home_f.data)
    return PandaConfig(
        urdf=urdf,
        joint_names=tuple(names),
        locked_joints=locked,
        tray=tray,
        limits=limits,
        home=home,
        source=p,
    )
