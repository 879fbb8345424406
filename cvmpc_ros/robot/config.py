"""Robot profiles (``config/robots/<name>.yaml``: panda, fr3) as frozen, typed dataclasses.

A profile names the URDF (a file, a file shipped by a Python package, or a running robot's
``robot_description`` XML), the 7 arm joints, the tray mounting, the datasheet limits and the start
configurations. Link and joint names in a profile are written without a prefix: the URDF's own
names carry ``urdf_prefix`` and the robot's published names ``arm_prefix`` (franka_ros2 prefixes
every name with the arm id, ``fr3_`` by default), so :meth:`RobotConfig.urdf_text` renames the
URDF's links and joints from the one to the other. A URDF that ends at the flange (the FR3
description without the Franka Hand) gets the hand as a link fixed at the profile's ``hand``
placement, so the tray is mounted the same way on every arm.

:func:`load_robot_config` is the one loader; ``PandaConfig`` / :func:`load_panda_config` are the
names this module had when it knew only the Panda.
"""

from __future__ import annotations

import math
import site
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

from cvmpc_ros.errors import ConfigError, NotFoundError
from cvmpc_ros.paths import config_dir, resolve_named
from cvmpc_ros.yamlio import Fields, load_yaml

NQ = 7
#: the profile used when none is named (today's results are the Panda's)
DEFAULT_ROBOT = "panda"
#: sub-directory of ``config/`` holding the profiles
ROBOTS_DIR = "robots"


@dataclass(frozen=True)
class TrayConfig:
    """The tray plate, rigidly fixed to ``parent_frame``."""

    parent_frame: str  #: the (prefixed) frame it is fixed to, the hand
    xyz: tuple[float, float, float]  #: [m] tray-surface centre in the parent frame
    rotation: tuple[tuple[float, ...], ...]  #: parent <- tray rotation, 3x3 rows
    size: tuple[float, float, float]  #: [m] full extents (x, y, thickness)
    mass: float  #: [kg]

    def rotation_matrix(self) -> np.ndarray:
        """(3, 3) float64 rotation parent <- tray."""
        return np.array(self.rotation, dtype=np.float64)


@dataclass(frozen=True)
class PositionVelocityLimit:
    """A velocity limit that depends on the joint position (Franka FR3), per joint i:

        dq_max_i(q) = min(v_i, max(0, -offset_i + sqrt(2 deceleration_i (upper_i - q_i))))
        dq_min_i(q) = max(-v_i, min(0, offset_i - sqrt(2 deceleration_i (q_i - lower_i))))

    with v_i the joint's constant velocity limit (:attr:`JointLimits.velocity`). Each is 0 at
    ``offset_i^2 / (2 deceleration_i)`` inside the position range; between the bounds the joint
    may always stop.
    """

    offset: tuple[float, ...]  #: [rad/s] (nq,)
    deceleration: tuple[float, ...]  #: [rad/s^2] (nq,)
    lower: tuple[float, ...]  #: [rad] (nq,) the position each lower bound is measured from
    upper: tuple[float, ...]  #: [rad] (nq,) the position each upper bound is measured from

    def bounds(self, q: np.ndarray, v_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) [rad/s], each of q's shape (..., nq): the velocity interval at positions q.

        ``v_max`` (nq,) [rad/s] is the constant limit the bounds are capped at.
        """
        q = np.asarray(q, dtype=np.float64)
        off = np.array(self.offset)
        two_d = 2.0 * np.array(self.deceleration)
        hi = np.minimum(v_max, np.maximum(0.0, -off + np.sqrt(np.maximum(0.0, two_d * (np.array(self.upper) - q)))))
        lo = np.maximum(-v_max, np.minimum(0.0, off - np.sqrt(np.maximum(0.0, two_d * (q - np.array(self.lower))))))
        return lo, hi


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
    #: [rad] (nq,) datasheet position range that replaces the URDF's (None: the URDF's)
    position_lower: tuple[float, ...] | None = None
    position_upper: tuple[float, ...] | None = None  #: [rad] (nq,)
    #: the position-dependent velocity limit (None: the constant ``velocity`` only)
    position_velocity: PositionVelocityLimit | None = None


@dataclass(frozen=True)
class HandMount:
    """The Franka Hand as a link fixed to the flange, for a URDF that ends at the flange."""

    parent: str  #: (prefixed) flange link, e.g. ``fr3_link8``
    link: str  #: (prefixed) name of the added hand link, e.g. ``fr3_hand``
    xyz: tuple[float, float, float]  #: [m] flange -> hand translation
    rpy: tuple[float, float, float]  #: [rad] flange -> hand roll, pitch, yaw
    mass: float  #: [kg]
    com: tuple[float, float, float]  #: [m] centre of mass in the hand frame
    inertia: tuple[float, float, float]  #: [kg m^2] principal moments about the CoM (hand axes)


@dataclass(frozen=True)
class RobotConfig:
    """Everything about the robot that kinematics, simulator and controllers share."""

    urdf: Path  #: resolved URDF path (the profile's file; unused when ``description`` is given)
    joint_names: tuple[str, ...]  #: (nq,) the published (prefixed) arm joint names
    locked_joints: tuple[tuple[str, float], ...]  #: (name, value [m] or [rad]), prefixed
    tray: TrayConfig
    limits: JointLimits
    home: tuple[tuple[str, tuple[float, ...]], ...]  #: (name, q [rad])
    source: Path | None = None  #: the YAML file it came from
    name: str = DEFAULT_ROBOT  #: profile name ('panda', 'fr3')
    urdf_prefix: str = "panda_"  #: the prefix of link / joint names in the URDF source
    arm_prefix: str = "panda_"  #: the prefix of the published names
    base_frame: str = "panda_link0"  #: (prefixed) robot base = ``world``
    hand: HandMount | None = None  #: added to a URDF without the hand (None: the URDF has it)
    meshes: bool = True  #: the URDF's mesh files resolve on this machine
    #: URDF XML of a running robot (``robot_description``); replaces ``urdf`` (names already published)
    description: str | None = None

    def home_q(self, name: str) -> np.ndarray:
        """(nq,) start configuration ``name`` ('center', 'left', ...)."""
        homes = dict(self.home)
        if name not in homes:
            raise ConfigError(
                f"unknown start '{name}'; available: {', '.join(homes)}", path=self.source, field="home"
            )
        return np.array(homes[name], dtype=np.float64)

    @property
    def urdf_label(self) -> str:
        """Where the model comes from, for messages: the URDF path or 'robot_description'."""
        return "robot_description" if self.description is not None else str(self.urdf)

    def urdf_text(self) -> str:
        """The URDF XML every model is built from: links and joints renamed to ``arm_prefix`` and
        the hand added (:attr:`hand`) when the source lacks it.

        Raises:
            ConfigError: (field robot.urdf / robot_description) the XML does not parse.
        """
        field = "robot_description" if self.description is not None else "robot.urdf"
        text = self.description if self.description is not None else self.urdf.read_text()
        rename = self.description is None and self.urdf_prefix != self.arm_prefix
        if not rename and self.hand is None:
            return text
        try:
            root = ET.fromstring(text)
        except ET.ParseError as exc:
            raise ConfigError(f"not valid URDF XML: {exc}", path=self.source, field=field) from exc
        if rename:
            _rename(root, self.urdf_prefix, self.arm_prefix)
        links = {el.get("name") for el in root.iter("link")}
        if self.hand is not None and self.hand.link not in links:
            if self.hand.parent in links:
                _add_hand(root, self.hand)
            elif self.description is None:
                raise ConfigError(f"flange link '{self.hand.parent}' not in {self.urdf_label}",
                                  path=self.source, field="robot.hand.parent")
            # a robot_description with other names: the model's joint-name check says so
        return ET.tostring(root, encoding="unicode")


#: the old name, kept for the code written when the Panda was the only robot
PandaConfig = RobotConfig


def _rename(root: ET.Element, old: str, new: str) -> None:
    """Rename every link and joint ``old + rest`` (and the references to it) to ``new + rest``."""

    def ren(name: str | None) -> str | None:
        if name is None or not name.startswith(old):
            return name
        return new + name[len(old):]

    for el in root.iter():
        if el.tag in ("link", "joint") and el.get("name") is not None:  # a joint of <transmission> too
            el.set("name", ren(el.get("name")) or "")
        elif el.tag in ("parent", "child") and el.get("link") is not None:
            el.set("link", ren(el.get("link")) or "")
        elif el.tag == "mimic" and el.get("joint") is not None:
            el.set("joint", ren(el.get("joint")) or "")


def _fmt(values: tuple[float, ...]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _add_hand(root: ET.Element, hand: HandMount) -> None:
    """Append the hand link and its fixed joint to the flange to the URDF tree ``root``."""
    link = ET.SubElement(root, "link", name=hand.link)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(hand.com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(hand.mass))
    ixx, iyy, izz = hand.inertia
    ET.SubElement(inertial, "inertia", ixx=repr(ixx), iyy=repr(iyy), izz=repr(izz), ixy="0", ixz="0", iyz="0")
    joint = ET.SubElement(root, "joint", name=f"{hand.link}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=hand.parent)
    ET.SubElement(joint, "child", link=hand.link)
    ET.SubElement(joint, "origin", xyz=_fmt(hand.xyz), rpy=_fmt(hand.rpy))


def default_urdf() -> Path:
    """The Panda URDF shipped by the PyPI package ``example-robot-data`` (cmeel prefix)."""
    rel = Path("share/example-robot-data/robots/panda_description/urdf/panda.urdf")
    roots = [Path(p) / "cmeel.prefix" for p in (*site.getsitepackages(), *sys.path) if p]
    roots.append(Path("/opt/ros/jazzy"))  # a ROS install of example-robot-data
    for root in roots:
        if (root / rel).is_file():
            return root / rel
    raise NotFoundError("urdf", f"{rel} (pip install example-robot-data)")


def package_urdf(distribution: str, resource: str) -> Path:
    """A URDF file shipped inside an installed Python distribution, without importing it.

    Raises:
        NotFoundError: the distribution is not installed or lacks the file.
    """
    try:
        dist = metadata.distribution(distribution)
    except metadata.PackageNotFoundError as exc:
        raise NotFoundError("urdf", f"{resource} of the Python package {distribution} "
                            f"(pip install --no-deps {distribution})") from exc
    p = Path(str(dist.locate_file(resource)))
    if not p.is_file():
        raise NotFoundError("urdf", f"{resource} in {distribution} {dist.version} ({p})")
    return p


def robot_profile_path(robot: str | Path = DEFAULT_ROBOT) -> Path:
    """The profile file of ``robot``: a name in ``config/robots/`` or a YAML path.

    Raises:
        NotFoundError: listing the shipped profiles.
    """
    return resolve_named("robot", ROBOTS_DIR, robot)


def _names(f: Fields, key: str, prefix: str, n: int | None = None) -> tuple[str, ...]:
    raw = f.raw(key)
    if not isinstance(raw, list) or not all(isinstance(x, str) and x for x in raw) or (n is not None and len(raw) != n):
        raise ConfigError(f"expected {n if n is not None else 'a list of'} names", path=f.path, field=f._name(key))
    if len(set(raw)) != len(raw):
        raise ConfigError("duplicate names", path=f.path, field=f._name(key))
    return tuple(prefix + x for x in raw)


def _prefix(value: str, field: str, path: Path) -> str:
    if any(c.isspace() for c in value) or "/" in value:
        raise ConfigError(f"a name prefix has no spaces or '/', got {value!r}", path=path, field=field)
    return value


def load_robot_config(robot: str | Path = DEFAULT_ROBOT, *, arm_prefix: str | None = None,
                      robot_description: str | None = None) -> RobotConfig:
    """Read a robot profile into a :class:`RobotConfig`.

    Args:
        robot: a profile name of ``config/robots/`` ('panda', 'fr3') or the path of a profile YAML.
        arm_prefix: the prefix of the published joint / link names (None: the profile's
            ``robot.arm_prefix``), e.g. ``left_fr3_`` for a second arm. Ignored names stay as they are.
        robot_description: URDF XML of a running robot (its ``robot_description`` parameter) to
            build the model from instead of the profile's file; its joint names must be the
            profile's, with ``arm_prefix`` (checked when the model is built).

    Raises:
        NotFoundError: no such profile (the message lists the shipped ones), or the URDF file of
            the profile is not installed.
        ConfigError: naming the field and the file for any invalid value, or a URDF path that
            does not exist.
    """
    p = robot_profile_path(robot)
    f = Fields(load_yaml(p), p)
    r = f.sub("robot")
    name = r.str("name", p.stem)
    urdf_prefix = _prefix(r.str("urdf_prefix", ""), "robot.urdf_prefix", p)
    prefix = _prefix(r.str("arm_prefix", urdf_prefix) if arm_prefix is None else arm_prefix, "robot.arm_prefix", p)
    urdf_s = r.str("urdf", "")
    if r.has("urdf_package"):
        pkg = r.sub("urdf_package")
        urdf = package_urdf(pkg.str("distribution"), pkg.str("resource"))
        if urdf_s:
            raise ConfigError("give either robot.urdf or robot.urdf_package", path=p, field="robot.urdf")
    elif urdf_s:
        urdf = Path(urdf_s)
        if not urdf.is_absolute():
            urdf = (p.parent / urdf).resolve()
        if not urdf.is_file():
            raise ConfigError(f"URDF file does not exist: {urdf}", path=p, field="robot.urdf")
    else:
        urdf = default_urdf()
    if robot_description is not None and not robot_description.strip():
        raise ConfigError("robot_description is empty", path=p, field="robot_description")
    names = _names(r, "joint_names", prefix, NQ)
    locked_raw = r.raw("locked_joints", {})
    if not isinstance(locked_raw, dict):
        raise ConfigError("expected a mapping name: value", path=p, field="robot.locked_joints")
    locked = tuple(
        (prefix + str(k), Fields(locked_raw, p, "robot.locked_joints.").float(str(k))) for k in locked_raw
    )
    hand = None
    if r.has("hand"):
        h = r.sub("hand")
        xyz, rpy, com = h.floats("xyz", length=3), h.floats("rpy", length=3), h.floats("com", length=3)
        inertia = h.floats("inertia", length=3, gt=0.0)
        hand = HandMount(parent=prefix + h.str("parent"), link=prefix + h.str("link"),
                         xyz=(xyz[0], xyz[1], xyz[2]), rpy=(rpy[0], rpy[1], rpy[2]), mass=h.float("mass", gt=0.0),
                         com=(com[0], com[1], com[2]), inertia=(inertia[0], inertia[1], inertia[2]))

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
        parent_frame=prefix + t.str("parent_frame"),
        xyz=(xyz[0], xyz[1], xyz[2]),
        rotation=tuple(tuple(float(x) for x in row) for row in rot),
        size=(size[0], size[1], size[2]),
        mass=t.float("mass", gt=0.0),
    )

    lim = f.sub("limits")
    velocity = lim.floats("velocity", length=NQ, gt=0.0)
    q_lo = lim.floats("position_lower", None, length=NQ) if lim.has("position_lower") else None
    q_hi = lim.floats("position_upper", None, length=NQ) if lim.has("position_upper") else None
    if (q_lo is None) != (q_hi is None):
        raise ConfigError("give both position_lower and position_upper, or neither", path=p,
                          field="limits.position_upper" if q_hi is None else "limits.position_lower")
    if q_lo is not None and q_hi is not None:
        for i, (lo, hi) in enumerate(zip(q_lo, q_hi, strict=True)):
            if not lo < hi:
                raise ConfigError(f"joint {i + 1}: lower {lo} >= upper {hi}", path=p,
                                  field=f"limits.position_upper[{i}]")
    pv = None
    if lim.has("position_velocity"):
        v = lim.sub("position_velocity")
        pv = PositionVelocityLimit(
            offset=_nonneg(v, "offset"),
            deceleration=v.floats("deceleration", length=NQ, gt=0.0),
            lower=v.floats("lower", length=NQ),
            upper=v.floats("upper", length=NQ),
        )
        for i, (lo, hi) in enumerate(zip(pv.lower, pv.upper, strict=True)):
            if not lo < hi:
                raise ConfigError(f"joint {i + 1}: lower {lo} >= upper {hi}", path=p,
                                  field=f"limits.position_velocity.upper[{i}]")
    limits = JointLimits(
        velocity=velocity,
        acceleration=lim.floats("acceleration", length=NQ, gt=0.0),
        jerk=lim.floats("jerk", length=NQ, gt=0.0),
        torque=lim.floats("torque", length=NQ, gt=0.0),
        cartesian_linear_velocity=lim.float("cartesian_linear_velocity", gt=0.0),
        cartesian_linear_acceleration=lim.float("cartesian_linear_acceleration", gt=0.0),
        cartesian_angular_velocity=lim.float("cartesian_angular_velocity", gt=0.0),
        position_lower=q_lo,
        position_upper=q_hi,
        position_velocity=pv,
    )
    home_f = f.sub("home")
    home = tuple((str(k), home_f.floats(str(k), length=NQ)) for k in home_f.data)
    if q_lo is not None and q_hi is not None:
        for k, q in home:
            bad = [i + 1 for i, x in enumerate(q) if not q_lo[i] < x < q_hi[i]]
            if bad:
                raise ConfigError(f"joint(s) {bad} outside the position range", path=p, field=f"home.{k}")
    return RobotConfig(
        urdf=urdf,
        joint_names=names,
        locked_joints=locked,
        tray=tray,
        limits=limits,
        home=home,
        source=p,
        name=name,
        urdf_prefix=urdf_prefix,
        arm_prefix=prefix,
        base_frame=prefix + r.str("base_frame", "link0"),
        hand=hand,
        meshes=r.bool("meshes", True),
        description=robot_description,
    )


def _nonneg(f: Fields, key: str) -> tuple[float, ...]:
    vals = f.floats(key, length=NQ)
    for i, x in enumerate(vals):
        if x < 0.0 or not math.isfinite(x):
            raise ConfigError(f"must be >= 0, got {x}", path=f.path, field=f"{f._name(key)}[{i}]")
    return vals


def load_panda_config(path: str | Path | None = None) -> RobotConfig:
    """The Panda profile (or the profile at ``path``): :func:`load_robot_config` under its old name."""
    return load_robot_config(DEFAULT_ROBOT if path is None else Path(path))


def robot_names() -> list[str]:
    """The shipped profile names (``config/robots/*.yaml``)."""
    return sorted(q.stem for q in (config_dir() / ROBOTS_DIR).glob("*.yaml"))
