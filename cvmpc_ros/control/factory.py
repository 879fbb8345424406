"""Build a named controller (``config/controllers/<name>.yaml``) for an object."""

from __future__ import annotations

from pathlib import Path

import torch

from cvmpc_ros.control.controller import WaiterController
from cvmpc_ros.control.spec import load_controller_spec
from cvmpc_ros.control.workspace import Workspace, load_workspace
from cvmpc_ros.objects import ObjectSpec, load_object
from cvmpc_ros.robot.model import PandaModel, build_panda_model


def make_controller(name: str | Path, obj: str | Path | ObjectSpec | None, *, mu: float | None = None,
                    panda: PandaModel | None = None, workspace: Workspace | None = None,
                    device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> WaiterController:
    """The controller ``name`` believing ``obj``'s properties (``mu`` overrides its nominal mu).

    Raises:
        NotFoundError: unknown controller or object (lists the available names).
        ConfigError: an invalid controller file.
    """
    spec = load_controller_spec(name, mu=mu)
    o = obj if isinstance(obj, ObjectSpec) or obj is None else load_object(obj)
    return WaiterController(spec, panda or build_panda_model(), o, workspace or load_workspace(),
                            device=device, dtype=dtype)
