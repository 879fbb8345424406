"""The MuJoCo waiter scene: the robot (from the same URDF Pinocchio loads), a tray, an object.

The robot is compiled by MuJoCo's own URDF importer from the URDF text of the robot profile
(:meth:`RobotConfig.urdf_text`: the profile's file renamed to the arm prefix, with the hand added
where the file lacks it, or a ``robot_description``), so the simulator and the Pinocchio
kinematics cannot drift apart. The URDF text
is prepared first: the COLLADA visual meshes (MuJoCo cannot read ``.dae``) are dropped, the
``package://`` mesh URIs of the STL collision meshes are resolved to absolute paths, and the
importer is told not to fuse static bodies (so the hand stays a body). The collision meshes
are kept as visual-only geoms where the profile's meshes resolve (Panda; the FR3 profile has
none): the arm collides with nothing.

Scene contents:

- the 7 arm joints (``panda_joint1..7``, ``fr3_joint1..7``; qpos/qvel addresses 0..6) with torque
  motors limited to the config torque limits; the finger joints are removed and the finger bodies fixed at the
  configured (locked) openings;
- a body ``tray`` welded to the hand (``panda_hand``, ``fr3_hand``) at the configured placement (its
  frame: origin at the centre of the top surface, z the surface normal), with one box geom ``tray_plate``;
- a free body ``object`` (free joint ``object_joint``) whose frame {B} is the centre of the
  object's bottom face (as in :mod:`cvmpc_ros.objects`), with one geom ``object_geom``;
- one explicit contact pair ``tray_plate``–``object_geom`` with the object's friction mu: it is the
  only contact in the scene (every geom has contype = conaffinity = 0);
- a keyframe ``home``: the arm at the config home ``center``, the object resting on the level tray.

``mount='slide'`` builds a test variant without the robot: the tray hangs in the world on three
slide joints (``tray_x``, ``tray_y``, ``tray_z``), is heavy (:data:`SLIDE_TRAY_MASS`) and
gravity-compensated, so a force ``SLIDE_TRAY_MASS * a`` on a joint accelerates it at exactly ``a``
(up to the object's reaction, a relative error of m_object / SLIDE_TRAY_MASS).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.objects import ObjectSpec, load_object
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import DEFAULT_ROBOT, RobotConfig, load_robot_config
from cvmpc_ros.yamlio import Fields, load_yaml

TRAY_BODY = "tray"
TRAY_GEOM = "tray_plate"
OBJECT_BODY = "object"
OBJECT_JOINT = "object_joint"
OBJECT_GEOM = "object_geom"
HOME_KEY = "home"
HOME_START = "center"
MOUNTS = ("arm", "slide")
SLIDE_JOINTS = ("tray_x", "tray_y", "tray_z")
#: [kg] mass of the tray in the ``slide`` variant (a near-kinematic stand-in for the arm)
SLIDE_TRAY_MASS = 1000.0
#: [m] world position of the tray-surface centre in the ``slide`` variant (slide joints at 0)
SLIDE_TRAY_POS = (0.0, 0.0, 0.5)
#: contact points on a cylinder's rim, and the radius [m] of the sphere that makes each
RIM_POINTS = 16
RIM_SPHERE_RADIUS = 0.0005
CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


@dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo options and the tray-object contact (section ``physics`` of ``config/sim.yaml``)."""

    timestep: float = 0.001  #: [s] physics step (1 kHz)
    cone: str = "elliptic"  #: friction cone model, 'elliptic' or 'pyramidal'
    impratio: float = 10.0  #: [-] frictional-to-normal impedance ratio
    iterations: int = 100  #: [-] main constraint-solver iterations
    tolerance: float = 1e-10  #: [-] main solver tolerance
    noslip_iterations: int = 10  #: [-] noslip post-processing iterations (0 = off)
    noslip_tolerance: float = 1e-8  #: [-]
    condim: int = 3  #: [-] contact dimensionality of the tray-object pair (3, 4 or 6)
    solref: tuple[float, float] = (0.005, 1.0)  #: [s, -] contact time constant, damping ratio
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)  #: impedance
    margin: float = 0.0  #: [m] contact margin
    gravity: float = 9.81  #: [m/s^2] magnitude, along -z of the world
    source: Path | None = None  #: the YAML file it came from


def load_physics_config(path: str | Path | None = None) -> PhysicsConfig:
    """Section ``physics`` of ``config/sim.yaml`` (or ``path``).

    Raises:
        ConfigError: naming the field and the file.
    """
    p = Path(path) if path is not None else config_dir() / "sim.yaml"
    f = Fields(load_yaml(p), p).sub("physics")
    d = PhysicsConfig()
    solref = f.floats("solref", d.solref, length=2, gt=0.0)
    solimp = f.floats("solimp", d.solimp, length=5)
    condim = f.int("condim", d.condim, ge=1)
    if condim not in (3, 4, 6):
        raise ConfigError(f"must be 3, 4 or 6, got {condim}", path=p, field="physics.condim")
    return PhysicsConfig(
        timestep=f.float("timestep", d.timestep, gt=0.0, le=0.01),
        cone=f.str("cone", d.cone, choices=tuple(CONES)),
        impratio=f.float("impratio", d.impratio, ge=1.0),
        iterations=f.int("iterations", d.iterations, ge=1),
        tolerance=f.float("tolerance", d.tolerance, ge=0.0),
        noslip_iterations=f.int("noslip_iterations", d.noslip_iterations, ge=0),
        noslip_tolerance=f.float("noslip_tolerance", d.noslip_tolerance, ge=0.0),
        condim=condim,
        solref=(solref[0], solref[1]),
        solimp=(solimp[0], solimp[1], solimp[2], solimp[3], solimp[4]),
        margin=f.float("margin", d.margin, ge=0.0),
        gravity=f.float("gravity", d.gravity, ge=0.0),
        source=p,
    )


@dataclass(frozen=True)
class Scene:
    """A compiled waiter scene and the indices the simulator needs.

    Attributes:
        spec: the MjSpec it was compiled from (``spec.to_xml()`` gives the MJCF).
        model: the compiled MjModel.
        object: the object on the tray.
        mount: 'arm' (the robot holds the tray) or 'slide' (tray on slide joints, no robot).
        panda: the robot config (also for 'slide', where it gives the tray geometry).
        physics: the physics config.
        tray_body, object_body: body ids.
        robot_qpos, robot_dof: (7,) int qpos / dof addresses of the arm joints ('arm'), or of the
            slide joints (3,) ('slide').
        object_qpos: qpos address of the object's free joint (7 entries: pos, quat w-x-y-z).
        object_dof: dof address of the object's free joint (6 entries).
        home_key: keyframe id of ``home``.
    """

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    object: ObjectSpec
    mount: str
    panda: RobotConfig
    physics: PhysicsConfig
    tray_body: int
    object_body: int
    robot_qpos: np.ndarray
    robot_dof: np.ndarray
    object_qpos: int
    object_dof: int
    home_key: int

    def to_xml(self) -> str:
        """The scene as a standalone MJCF string (absolute mesh paths).

        MuJoCo's XML writer keeps 6 significant digits; the body placements, inertials and the
        keyframe are rewritten at full double precision from the compiled model, so the file
        compiles to the same kinematics as :attr:`model` (to ~1e-15, not ~1e-6).
        """
        return _full_precision_xml(str(self.spec.to_xml()), self.model)


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _full_precision_xml(xml: str, model: mujoco.MjModel) -> str:
    """``xml`` with body pos/quat, inertials and keyframes set at full precision from ``model``."""
    root = ET.fromstring(xml)
    for el in root.iter("body"):
        name = el.get("name")
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) if name else -1
        if bid <= 0:
            continue
        el.set("pos", _fmt(model.body_pos[bid]))
        el.set("quat", _fmt(model.body_quat[bid]))
        for key in ("euler", "axisangle", "xyaxes", "zaxis"):
            el.attrib.pop(key, None)
        inertial = el.find("inertial")
        if inertial is not None:
            inertial.attrib.clear()
            inertial.set("pos", _fmt(model.body_ipos[bid]))
            inertial.set("quat", _fmt(model.body_iquat[bid]))
            inertial.set("mass", _fmt(model.body_mass[bid : bid + 1]))
            inertial.set("diaginertia", _fmt(model.body_inertia[bid]))
    for el in root.iter("key"):
        name = el.get("name")
        kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, name) if name else -1
        if kid >= 0:
            el.set("qpos", _fmt(model.key_qpos[kid]))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _mat_to_quat(rot: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion w-x-y-z of a (3, 3) rotation matrix."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=np.float64).reshape(9))
    return q


def _resolve_uri(uri: str, urdf: Path) -> Path | None:
    """Absolute path of a URDF mesh URI (``package://pkg/rest``, absolute, or relative), or None."""
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    if not uri.startswith("package://"):
        p = Path(uri)
        p = p if p.is_absolute() else urdf.parent / p
        return p.resolve() if p.is_file() else None
    pkg, _, rest = uri[len("package://"):].partition("/")
    for anc in urdf.resolve().parents:
        cands = [anc / pkg / rest, anc / "share" / pkg / rest]
        if anc.name == pkg:
            cands.insert(0, anc / rest)
        for cand in cands:
            if cand.is_file():
                return cand
    return None


def robot_spec(cfg: RobotConfig, *, meshes: bool = True) -> mujoco.MjSpec:
    """The robot of ``cfg`` (:meth:`RobotConfig.urdf_text`) as an MjSpec: fingers fixed at the locked
    values, no collisions.

    Args:
        cfg: the robot config (URDF path, locked joints, joint names).
        meshes: keep the STL collision meshes as visual-only geoms (else drop every URDF geom).

    Raises:
        ConfigError: (field robot.urdf) a mesh cannot be resolved or MuJoCo cannot parse the URDF;
            (robot.locked_joints / robot.joint_names) a configured joint is missing.
    """
    urdf = cfg.urdf
    src = cfg.urdf_label
    text = cfg.urdf_text()
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
    if not (meshes and cfg.meshes and cfg.description is None):
        text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)

    def _sub(m: re.Match[str]) -> str:
        resolved = _resolve_uri(m.group(2), urdf)
        if resolved is None:
            raise ConfigError(
                f"cannot resolve mesh '{m.group(2)}' of {src} (build the scene with meshes=False)",
                path=cfg.source,
                field="robot.urdf",
            )
        return f"{m.group(1)}{resolved}{m.group(3)}"

    text = re.sub(r"(<mesh\s+filename=\")([^\"]+)(\")", _sub, text)
    compiler = '<mujoco><compiler fusestatic="false" discardvisual="false" strippath="false"/></mujoco>'
    text, n = re.subn(r"(<robot\b[^>]*>)", lambda m: m.group(1) + compiler, text, count=1)
    if n != 1:
        raise ConfigError(f"no <robot> element in {src}", path=cfg.source, field="robot.urdf")
    try:
        spec = mujoco.MjSpec.from_string(text)
    except ValueError as exc:
        raise ConfigError(f"MuJoCo cannot load {src}: {exc}", path=cfg.source, field="robot.urdf") from exc

    joints = {j.name: j for j in spec.joints}
    for name, value in cfg.locked_joints:
        if name not in joints:
            if cfg.description is not None or cfg.hand is not None:
                continue  # a description without the hand, or the profile's added hand (no fingers)
            raise ConfigError(f"joint '{name}' not in {src}", path=cfg.source, field="robot.locked_joints")
        j = joints.pop(name)
        body = j.parent
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array(body.quat, dtype=np.float64))
        axis = np.array(j.axis, dtype=np.float64)
        if j.type == mujoco.mjtJoint.mjJNT_SLIDE:
            body.pos = np.array(body.pos) + rot.reshape(3, 3) @ axis * value
        elif j.type == mujoco.mjtJoint.mjJNT_HINGE:
            dq = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, axis, value)
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, np.array(body.quat, dtype=np.float64), dq)
            body.quat = out
        else:
            raise ConfigError(f"joint '{name}' must be revolute or prismatic to lock",
                              path=cfg.source, field="robot.locked_joints")
        spec.delete(j)
    locked = {name for name, _ in cfg.locked_joints}
    for eq in list(spec.equalities):  # URDF <mimic> couplings of the (now removed) finger joints
        if eq.name1 in locked or eq.name2 in locked:
            spec.delete(eq)
    if tuple(joints) != cfg.joint_names:
        raise ConfigError(
            f"URDF's actuated joints {list(joints)} differ from the config's {list(cfg.joint_names)}",
            path=cfg.source,
            field="robot.joint_names",
        )
    for name in cfg.joint_names:
        # the URDF's joint friction (the FR3's 0.2 N m, for Gazebo) is compensated by the robot
        # itself (the torque it is commanded comes on top of its own gravity and friction
        # compensation): as on the Panda, whose URDF has none, the simulated joints have none
        joints[name].frictionloss = 0.0
    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
        g.rgba = [0.85, 0.85, 0.88, 1.0]
    for i, name in enumerate(cfg.joint_names):
        act = spec.add_actuator()
        act.name = f"{name}_motor"
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-cfg.limits.torque[i], cfg.limits.torque[i]]
    return spec


def _box_inertia(mass: float, size: tuple[float, float, float]) -> list[float]:
    x, y, z = size
    return [mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0, mass * (x * x + y * y) / 12.0]


def build_scene(
    object_spec: ObjectSpec | str | Path,
    panda_cfg: RobotConfig | str | Path | None = None,
    *,
    physics: PhysicsConfig | None = None,
    mount: str = "arm",
    meshes: bool = True,
) -> Scene:
    """Build and compile the waiter scene.

    Args:
        object_spec: the object (an ObjectSpec, a shipped name or a YAML path).
        panda_cfg: robot + tray config: a RobotConfig, a profile name / path (default the Panda).
        physics: MuJoCo options and contact parameters (default ``config/sim.yaml``).
        mount: 'arm' (the robot holds the tray) or 'slide' (the tray on x/y/z slide joints).
        meshes: keep the robot's STL meshes as visual geoms.

    Returns:
        A :class:`Scene` with the compiled model and its indices.

    Raises:
        ConfigError / NotFoundError: bad object, robot config or physics config.
    """
    obj = object_spec if isinstance(object_spec, ObjectSpec) else load_object(object_spec)
    cfg = panda_cfg if isinstance(panda_cfg, RobotConfig) else load_robot_config(
        DEFAULT_ROBOT if panda_cfg is None else panda_cfg)
    phys = physics if physics is not None else load_physics_config()
    if mount not in MOUNTS:
        raise ConfigError(f"unknown mount '{mount}'; available: {', '.join(MOUNTS)}", field="mount")
    tray_cfg = cfg.tray

    if mount == "arm":
        spec = robot_spec(cfg, meshes=meshes)
        parents = {b.name: b for b in spec.bodies}
        if tray_cfg.parent_frame not in parents:
            raise ConfigError(f"body '{tray_cfg.parent_frame}' not in {cfg.urdf_label}", path=cfg.source,
                              field="tray.parent_frame")
        tray = parents[tray_cfg.parent_frame].add_body(name=TRAY_BODY)
        tray.pos = list(tray_cfg.xyz)
        tray.quat = _mat_to_quat(tray_cfg.rotation_matrix())
        tray_mass = tray_cfg.mass
    else:
        spec = mujoco.MjSpec()
        spec.modelname = "tray_on_slides"
        tray = spec.worldbody.add_body(name=TRAY_BODY)
        tray.pos = list(SLIDE_TRAY_POS)
        tray.gravcomp = 1.0
        for name, axis in zip(SLIDE_JOINTS, np.eye(3), strict=True):
            j = tray.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE)
            j.axis = axis
        tray_mass = SLIDE_TRAY_MASS
    spec.modelname = f"waiter_{obj.name}" if mount == "arm" else f"waiter_{obj.name}_slide"

    # The tray plate: top surface at the tray frame's origin.
    tx, ty, tz = tray_cfg.size
    tray.explicitinertial = True
    tray.mass = tray_mass
    tray.ipos = [0.0, 0.0, -tz / 2.0]
    tray.inertia = _box_inertia(tray_mass, tray_cfg.size)
    plate = tray.add_geom(name=TRAY_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX)
    plate.size = [tx / 2.0, ty / 2.0, tz / 2.0]
    plate.pos = [0.0, 0.0, -tz / 2.0]
    plate.contype = 0
    plate.conaffinity = 0
    plate.mass = 0.0
    plate.rgba = [0.55, 0.35, 0.2, 1.0]

    # The object: body frame {B} at the centre of the bottom face.
    body = spec.worldbody.add_body(name=OBJECT_BODY)
    body.add_freejoint(name=OBJECT_JOINT)
    body.explicitinertial = True
    body.mass = obj.mass
    body.ipos = obj.com
    body.inertia = np.diag(obj.inertia())
    geom = body.add_geom(name=OBJECT_GEOM)
    if obj.shape == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = [obj.size[0] / 2.0, obj.size[1] / 2.0, obj.size[2] / 2.0]
    else:
        geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        geom.size = [obj.radius, obj.height / 2.0, 0.0]
    geom.pos = [0.0, 0.0, obj.height / 2.0]
    geom.contype = 0
    geom.conaffinity = 0
    geom.mass = 0.0
    geom.rgba = [0.2, 0.45, 0.85, 1.0]

    if obj.shape == "box":
        contact_geoms = [OBJECT_GEOM]
    else:
        # A cylinder touches the tray on its bottom rim: RIM_POINTS tiny spheres whose lowest
        # points lie exactly on the rim give well-defined contact points (MuJoCo's generic
        # cylinder-box collision picks 4 points that wander around the rim).
        contact_geoms = []
        for k, (x, y, _z) in enumerate(obj.contact_points(n_rim=RIM_POINTS)):
            s = body.add_geom(name=f"{OBJECT_GEOM}_rim{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE)
            s.size = [RIM_SPHERE_RADIUS, 0.0, 0.0]
            s.pos = [x, y, RIM_SPHERE_RADIUS]
            s.contype = 0
            s.conaffinity = 0
            s.mass = 0.0
            s.group = 3
            s.rgba = [0.1, 0.1, 0.1, 1.0]
            contact_geoms.append(s.name)
    for gname in contact_geoms:
        pair = spec.add_pair(name=f"tray_{gname}")
        pair.geomname1 = TRAY_GEOM
        pair.geomname2 = gname
        pair.condim = phys.condim
        pair.friction = [obj.mu, obj.mu, 0.005, 0.0001, 0.0001]
        pair.solref = list(phys.solref)
        pair.solimp = list(phys.solimp)
        pair.margin = phys.margin

    opt = spec.option
    opt.timestep = phys.timestep
    opt.cone = CONES[phys.cone]
    opt.impratio = phys.impratio
    opt.iterations = phys.iterations
    opt.tolerance = phys.tolerance
    opt.noslip_iterations = phys.noslip_iterations
    opt.noslip_tolerance = phys.noslip_tolerance
    opt.gravity = [0.0, 0.0, -phys.gravity]
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON

    model = spec.compile()
    joint_names = cfg.joint_names if mount == "arm" else SLIDE_JOINTS
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
    robot_qpos = np.array([model.jnt_qposadr[j] for j in jids], dtype=np.int64)
    robot_dof = np.array([model.jnt_dofadr[j] for j in jids], dtype=np.int64)
    ojid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, OBJECT_JOINT)
    oq = int(model.jnt_qposadr[ojid])

    # Keyframe 'home': arm at the config home, object resting on the tray at its nominal pose.
    data = mujoco.MjData(model)
    if mount == "arm":
        data.qpos[robot_qpos] = cfg.home_q(HOME_START)
    mujoco.mj_kinematics(model, data)
    tray_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TRAY_BODY)
    qpos = data.qpos.copy()
    qpos[oq:oq + 3] = data.xpos[tray_id]
    qpos[oq + 3:oq + 7] = data.xquat[tray_id]
    key = spec.add_key(name=HOME_KEY)
    key.qpos = qpos
    key.qvel = np.zeros(model.nv)
    key.ctrl = np.zeros(model.nu)
    model = spec.compile()
    return Scene(
        spec=spec,
        model=model,
        object=obj,
        mount=mount,
        panda=cfg,
        physics=phys,
        tray_body=tray_id,
        object_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY),
        robot_qpos=robot_qpos,
        robot_dof=robot_dof,
        object_qpos=oq,
        object_dof=int(model.jnt_dofadr[ojid]),
        home_key=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY),
    )


def write_scene_xml(path: str | Path, object_spec: ObjectSpec | str | Path, *,
                    panda_cfg: RobotConfig | str | Path | None = None, mount: str = "arm") -> Path:
    """Write the scene as a standalone MJCF file that ``mujoco.MjModel.from_xml_path`` loads.

    Returns:
        The path written.
    """
    scene = build_scene(object_spec, panda_cfg, mount=mount)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(scene.to_xml())
    return out


def object_pose_in_tray(model: mujoco.MjModel, data: mujoco.MjData,
                        scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The object's frame {B} in the tray frame (needs kinematics of ``data`` to be current).

    Returns:
        p (3,) [m] position and quat (4,) w-x-y-z of tray <- object.
    """
    rt = data.xmat[scene.tray_body].reshape(3, 3)
    pt = data.xpos[scene.tray_body]
    p = rt.T @ (data.xpos[scene.object_body] - pt)
    qt_inv = np.zeros(4)
    mujoco.mju_negQuat(qt_inv, data.xquat[scene.tray_body])
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, qt_inv, data.xquat[scene.object_body])
    return p, q
