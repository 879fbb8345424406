"""The controller node's parameters as one typed config, and what they build: ROS-free.

:class:`ControllerNodeConfig` holds every parameter of the ``controller`` node (names, defaults,
units, ranges); :data:`PARAMETERS` is the table the node declares them from and its ``--help``
lists; :func:`assemble` builds the robot model, the motion bounds, the named controller, its
rolling planner and the :class:`~cvmpc_ros.control.loop.ControlLoop` from them, :func:`describe`
says in one line what runs. The node (:mod:`cvmpc_ros.nodes.controller_node`) only declares,
wires and converts.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import torch

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.factory import make_controller
from cvmpc_ros.control.loop import ControlLoop, LoopConfig
from cvmpc_ros.control.motion_bounds import MotionBounds, MotionBoundsConfig, bounds_costs
from cvmpc_ros.control.spec import load_controller_spec
from cvmpc_ros.control.workspace import load_workspace
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.collision_spheres import load_spheres
from cvmpc_ros.robot.config import load_robot_config
from cvmpc_ros.robot.model import build_robot_model
from cvmpc_ros.yamlio import Fields, check_ranges, load_yaml, ranged

STAMP_MODES = ("robot", "zero")


@dataclass(frozen=True)
class ControllerNodeConfig:
    """The ``controller`` node's parameters (``config/controller.yaml``; the real arm's values in
    ``config/controller_real.yaml``)."""

    controller: str = "mpc-friction"  #: a name of config/controllers/ or a YAML path
    robot: str = "panda"  #: a name of config/robots/ (panda, fr3) or a YAML path
    arm_prefix: str = ""  #: joint name prefix ('': the profile's)
    robot_description: str = ""  #: URDF XML of the running robot ('': the profile's URDF)
    model: str = ""  #: value-ensemble model directory ('': the shipped default; ignored by mpc-*)
    object: str = "cube"  #: the object the controller believes (name or YAML path)
    mu: float = 0.0  #: [-] believed friction coefficient; <= 0: the object's own
    rate: float = ranged(50.0, gt=0.0)  #: [Hz] control rate (= 1 / the controller's period)
    sync: bool = False  #: one message per joint state of a new stamp instead of a timer
    #: [s] real time: each step's time budget, the optimizer's later iterations run only while they
    #: fit (0: every iteration; sync always runs every iteration)
    step_budget: float = ranged(0.016, ge=0.0, le=1.0)
    stale_timeout: float = ranged(0.05, gt=0.0)  #: [s] real time: no new joint state for this long: stale
    receive_timeout: float = ranged(1.0, gt=0.0)  #: [s] sync: no answer to a command for this long: stale
    stamp: str = "robot"  #: 'robot' (stamps on the robot clock) | 'zero' (start on arrival)
    world_frame: str = "world"  #: the frame goals must be in
    device: str = "cpu"  #: torch device
    torch_threads: int = ranged(1, ge=1, le=256)  #: torch intra-op threads
    start_enabled: bool = True  #: false: disabled (goals rejected) until ~/enable true
    halt_disables: bool = False  #: a halt also disables: ~/enable true and a new goal resume
    limit_fraction: float = ranged(1.0, gt=0.0, le=1.0)  #: [-] times the file's acceleration / jerk fractions
    motion_bounds: bool = True  #: check every sent knot against the workspace box and the table
    table_height: float = 0.0  #: [m] world z of the table top
    table_clearance: float = ranged(0.02, ge=0.0)  #: [m] every collision sphere this far above the table
    box_margin: float = ranged(0.03, ge=0.0)  #: [m] how far the tray origin may pass the workspace box
    bounds_cost_weight: float = ranged(1e5, ge=0.0)  #: [1/m^2] the bounds priced on the rollouts (0: off)
    collision: str = ""  #: collision-sphere file ('': config/collision.yaml)

    def validate(self) -> None:
        """ConfigError naming the parameter of the first invalid value."""
        check_ranges(self)
        if self.stamp not in STAMP_MODES:
            raise ConfigError(f"must be 'robot' or 'zero', got '{self.stamp}'", field="stamp")

    @classmethod
    def from_params_file(cls, path: str | Path | None = None) -> ControllerNodeConfig:
        """The values of a controller params file (``controller: ros__parameters:``; default
        config/controller.yaml), the defaults for what it leaves out; an unknown key is an error."""
        p = Path(path) if path is not None else config_dir() / "controller.yaml"
        f = Fields(load_yaml(p), p).sub("controller").sub("ros__parameters")
        known = {fl.name for fl in fields(cls)}
        for key in f.data:
            if key not in known:
                raise ConfigError("not a parameter of the controller node", path=p,
                                  field=f"controller.ros__parameters.{key}")
        cfg = cls(**dict(f.data))
        cfg.validate()
        return cfg

    def bounds_config(self) -> MotionBoundsConfig:
        cfg = MotionBoundsConfig(table_height=self.table_height, table_clearance=self.table_clearance,
                                 box_margin=self.box_margin, cost_weight=self.bounds_cost_weight)
        check_ranges(cfg)
        return cfg


#: (name, description) of each parameter, in the order of --help; defaults from ControllerNodeConfig
DESCRIPTIONS: dict[str, str] = {
    "controller": "controller name of config/controllers/ or a YAML path",
    "robot": "robot profile: a name of config/robots/ ('panda', 'fr3') or a YAML path: joint names, limits, "
             "model, starts",
    "arm_prefix": "joint name prefix ('': the profile's, panda_ / fr3_)",
    "robot_description": "URDF XML of the running robot (e.g. franka_ros2's robot_description) to build the "
                         "model from; its joint names must be the profile's ('': the profile's URDF)",
    "model": "value-ensemble model path for CV-MPC, empty = the shipped default (ignored by mpc-*)",
    "object": "the object the friction model believes (name or YAML path)",
    "mu": "friction coefficient it believes; <= 0: the object's own",
    "rate": "[Hz] control rate, must match the controller's period",
    "sync": "one message per joint state with a new stamp instead of a timer (lockstep)",
    "step_budget": "[s] real time: each MPC step's budget; an MPPI iteration after the first runs only if it is "
                   "predicted (at the last one's duration) to end within it of the step's start (0: every "
                   "iteration; sync mode always runs every iteration, as cvmpc eval does)",
    "stale_timeout": "[s] real time: no joint state of a new stamp for this long is stale",
    "receive_timeout": "[s] sync: no answer to a command for this long is stale",
    "stamp": "'robot': header.stamp on the robot clock (a late message changes nothing) | 'zero': start on "
             "arrival (points re-timed from the send time)",
    "world_frame": "frame goals must be in",
    "device": "torch device",
    "torch_threads": "torch intra-op threads",
    "start_enabled": "enabled from the start; false: goals are rejected until ~/enable true (the real arm)",
    "halt_disables": "a halt also disables: ~/enable true, then a new goal, resume",
    "limit_fraction": "[-] in (0, 1]: times the controller file's acceleration and jerk fractions, for the "
                      "safety filter, the rollouts and the braking tail",
    "motion_bounds": "check every sent knot, braking tail included: the tray origin inside the workspace box "
                     "(config/workspace.yaml) + box_margin, every collision sphere (config/collision.yaml) "
                     "table_clearance above the table plane",
    "table_height": "[m] world z of the table top (0: the plane the base stands on)",
    "table_clearance": "[m] every collision sphere at least this far above the table",
    "box_margin": "[m] how far the tray origin may pass the workspace box",
    "bounds_cost_weight": "[1/m^2] the same bounds priced on the MPC rollouts (tray only; 0: off)",
    "collision": "collision-sphere file, empty = the shipped config/collision.yaml",
}


def parameter_rows() -> list[tuple[str, Any, str]]:
    """(name, default, description) per parameter, in the order of :data:`DESCRIPTIONS` (the table
    the node declares; every field of :class:`ControllerNodeConfig` has one)."""
    defaults = {f.name: f.default for f in fields(ControllerNodeConfig)}
    assert set(defaults) == set(DESCRIPTIONS), set(defaults) ^ set(DESCRIPTIONS)
    return [(name, defaults[name], text) for name, text in DESCRIPTIONS.items()]


def parameters_help() -> str:
    """The parameter lines of the node's --help: name, description, (default)."""
    lines = []
    for name, default, text in parameter_rows():
        shown = repr(default) if isinstance(default, str) else str(default).lower() if isinstance(default, bool) \
            else f"{default:g}" if isinstance(default, float) else str(default)
        lines += textwrap.wrap(f"{text} (default {shown})", width=100, initial_indent=f"  {name:<19}",
                               subsequent_indent=" " * 21)
    return "\n".join(lines)


@dataclass
class Assembly:
    """What the parameters build."""

    controller: WaiterController
    loop: ControlLoop
    bounds: MotionBounds | None
    model_ignored: bool  #: a model was given to a controller without a value term


def assemble(cfg: ControllerNodeConfig) -> Assembly:
    """Robot model (profile, prefix, running robot's URDF), motion bounds, the named controller
    (with the limit fraction and, if weighted, the bounds cost), warmed up, its planner (braking
    tail within the bounds) and the loop.

    Raises:
        ConfigError and the loaders' errors: naming the bad parameter or file.
    """
    cfg.validate()
    torch.set_num_threads(cfg.torch_threads)
    torch.set_flush_denormal(True)  # denormals slow some CPU kernels tens of times
    has_values = load_controller_spec(cfg.controller).value_ensemble is not None
    robot = build_robot_model(load_robot_config(cfg.robot, arm_prefix=cfg.arm_prefix or None,
                                                robot_description=cfg.robot_description or None))
    workspace = load_workspace()
    bounds_cfg = cfg.bounds_config()
    bounds = MotionBounds(bounds_cfg, robot, load_spheres(cfg.collision or None), workspace) \
        if cfg.motion_bounds else None
    dtype = torch.float32
    costs = bounds_costs(bounds, dtype, cfg.device)
    ctl = make_controller(cfg.controller, cfg.object, mu=cfg.mu if cfg.mu > 0.0 else None, device=cfg.device,
                          model=(cfg.model or None) if has_values else None, panda=robot, workspace=workspace,
                          dtype=dtype, limit_fraction=cfg.limit_fraction, extra_costs=costs)
    if abs(cfg.rate * ctl.dt - 1.0) > 1e-6:
        raise ConfigError(f"{cfg.rate:g} Hz does not match the controller's period {ctl.dt:g} s "
                          f"(its trajectory knots lie on that grid)", field="rate")
    ctl.warm_up()
    budget = math.inf if cfg.sync or cfg.step_budget == 0.0 else cfg.step_budget
    loop = ControlLoop(ctl, ctl.planner(bounds, step_budget=budget), LoopConfig(
        stale_timeout=cfg.stale_timeout, receive_timeout=cfg.receive_timeout, sync=cfg.sync,
        world_frame=cfg.world_frame, start_enabled=cfg.start_enabled, halt_disables=cfg.halt_disables), bounds)
    return Assembly(controller=ctl, loop=loop, bounds=bounds, model_ignored=bool(cfg.model) and not has_values)


def describe(cfg: ControllerNodeConfig, built: Assembly) -> str:
    """One line on what runs, for the node's start-up log: controller, belief, mode and rate,
    stamps, committed periods, torch, enable and halt policies, limits and motion bounds."""
    budget = "" if cfg.sync else f", step budget {cfg.step_budget * 1e3:g} ms" if cfg.step_budget else \
        ", no step budget"
    return (
        f"controller '{cfg.controller}' believing '{cfg.object}'{f' mu {cfg.mu:g}' if cfg.mu > 0 else ''}, "
        f"{'sync (a message per joint state)' if cfg.sync else f'{cfg.rate:g} Hz'}{budget}, stamps '{cfg.stamp}', "
        f"commit {built.controller.spec.rolling.commit_periods} periods, torch {cfg.device} x{cfg.torch_threads}; "
        f"{'enabled' if cfg.start_enabled else 'disabled until ~/enable true'}, limits x{cfg.limit_fraction:g}, "
        f"halt {'disables' if cfg.halt_disables else 'waits for a new goal'}, motion bounds "
        f"{f'on (table z {cfg.table_height:g} m + {cfg.table_clearance:g} m)' if built.bounds else 'off'}")
