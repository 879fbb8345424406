"""Build a named controller (``config/controllers/<name>.yaml``) for an object."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.costs.base import CostTerm
from cvmpc_ros.control.limits import scale_limits
from cvmpc_ros.control.spec import ControllerSpec, load_controller_spec
from cvmpc_ros.control.workspace import Workspace, load_workspace
from cvmpc_ros.devices import check_device
from cvmpc_ros.errors import NotFoundError
from cvmpc_ros.objects import ObjectSpec, load_object
from cvmpc_ros.paths import config_dir
from cvmpc_ros.robot.config import RobotConfig
from cvmpc_ros.robot.model import RobotModel, build_robot_model

#: The shipped default models, by kind, relative to the config directory.
DEFAULT_MODELS = {"value_ensemble": "models/cvmpc_cube", "cost_ensemble": "models/learned_cost_cube"}


def resolve_model(path: str, kind: str) -> Path:
    """``path``, or the shipped default model of ``kind`` when empty."""
    if path:
        p = Path(path)
        if not p.exists():
            raise NotFoundError("model", str(p))
        return p
    p = config_dir() / DEFAULT_MODELS[kind]
    if not (p / "model.json").is_file():
        raise NotFoundError("model", f"{p} (the shipped default; regenerate it with scripts/make-default-model.sh)")
    return p


def value_cost(spec: ControllerSpec, device: torch.device, dtype: torch.dtype) -> list[CostTerm]:
    """The CV-MPC term of ``spec`` (empty if it has none)."""
    ve = spec.value_ensemble
    if ve is None:
        return []
    from cvmpc_ros.control.costs.value_ensemble import ValueEnsembleCost
    from cvmpc_ros.learning.model_io import load_model

    loaded = load_model(resolve_model(ve.model, ve.kind), expect_obs=ve.obs or None, expect_kind=ve.kind,
                        device=device)
    return [ValueEnsembleCost(ve, loaded.model, spec.mppi.horizon, loaded.gamma, device, dtype)]


def make_controller(name: str | Path, obj: str | Path | ObjectSpec | None, *, mu: float | None = None,
                    model: str | None = None, lam: float | None = None, members: int | None = None,
                    weight: float | None = None, panda: RobotModel | None = None, workspace: Workspace | None = None,
                    device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                    robot: str | Path | RobotConfig | None = None, limit_fraction: float = 1.0,
                    extra_costs: Sequence[CostTerm] = ()) -> WaiterController:
    """The controller ``name`` believing ``obj``'s properties (``mu`` overrides its nominal mu);
    ``model``/``lam``/``members``/``weight`` override a CV-MPC controller's model path, lambda, K and
    value-term weight. The robot: ``panda`` (a built model), else the profile ``robot`` (a name of
    ``config/robots/``, a YAML path or a RobotConfig; None: the Panda). ``limit_fraction`` multiplies
    the file's acceleration and jerk fractions (:func:`~cvmpc_ros.control.limits.scale_limits`);
    ``extra_costs`` come after the file's terms.

    Raises:
        NotFoundError: unknown controller, object or model (lists the available names).
        ConfigError: an invalid controller file or override.
        ModelError: a model of the wrong kind / observation set, or a damaged one.
    """
    dev = check_device(device)
    spec = scale_limits(load_controller_spec(name, mu=mu, model=model, lam=lam, members=members, weight=weight),
                        limit_fraction)
    o = obj if isinstance(obj, ObjectSpec) or obj is None else load_object(obj)
    return WaiterController(spec, panda or build_robot_model(robot), o, workspace or load_workspace(),
                            device=dev, dtype=dtype, extra_costs=[*value_cost(spec, dev, dtype), *extra_costs])
