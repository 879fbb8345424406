"""Named controller configurations (``config/controllers/<name>.yaml``) as typed specs.

A controller file holds the MPPI settings, the rollout's step schedule, the safety filter, and
one section per cost term (a section that is absent or has weight 0 disables the term).
``friction_cone`` may override the object's nominal properties (``nominal: {mu: 0.6}``): the
biased demonstrator.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvmpc_ros.control.braking import BrakingConfig
from cvmpc_ros.control.costs.friction_cone import FrictionConeCostConfig
from cvmpc_ros.control.costs.goal import GoalCostConfig
from cvmpc_ros.control.costs.joint_limits import JointLimitCostConfig
from cvmpc_ros.control.costs.manipulability import ManipulabilityCostConfig
from cvmpc_ros.control.costs.posture import PostureCostConfig
from cvmpc_ros.control.costs.stop import StopCostConfig
from cvmpc_ros.control.costs.tray_motion import OrientationCostConfig, TrayVelocityCostConfig
from cvmpc_ros.control.costs.value_ensemble import ValueEnsembleCostConfig
from cvmpc_ros.control.friction import FrictionModelConfig
from cvmpc_ros.control.rolling import RollingConfig
from cvmpc_ros.control.safety import SafetyConfig
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.mpc.optimizer import MPPIConfig
from cvmpc_ros.paths import available_names, resolve_named
from cvmpc_ros.yamlio import Fields, dataclass_from_mapping, load_yaml, ranged


@dataclass(frozen=True)
class RolloutConfig:
    dt: float = ranged(0.02, gt=0.0)  #: [s] control period = first step of the horizon
    #: [-] steps of length dt before the steps grow (>= 1: the first step is the control period)
    n_uniform: int = ranged(10, ge=1)
    dt_max: float = ranged(0.1, gt=0.0)  #: [s] length of the last step (>= dt: the steps grow)
    #: [rad] re-start rollouts from the measured q beyond this (0: at every step)
    reanchor_tolerance: float = ranged(0.05, ge=0.0)


@dataclass(frozen=True)
class NominalObject:
    """Overrides of the object's properties in the controller's model (None: the true value)."""

    mu: float | None = ranged(None, gt=0.0)  #: [-]
    mass: float | None = ranged(None, gt=0.0)  #: [kg]


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    description: str
    mppi: MPPIConfig
    rollout: RolloutConfig
    safety: SafetyConfig
    goal: GoalCostConfig
    joint_limits: JointLimitCostConfig
    stop: StopCostConfig
    manipulability: ManipulabilityCostConfig | None
    posture: PostureCostConfig | None
    tray_velocity: TrayVelocityCostConfig | None
    orientation: OrientationCostConfig | None
    friction_cone: FrictionConeCostConfig | None
    friction_model: FrictionModelConfig
    nominal: NominalObject
    value_ensemble: ValueEnsembleCostConfig | None = None  #: CV-MPC's conservative return
    rolling: RollingConfig = dataclasses.field(default_factory=RollingConfig)  #: committed / planned knots
    braking: BrakingConfig = dataclasses.field(default_factory=BrakingConfig)  #: every message's stop
    source: Path | None = None


KNOWN = {"description", "mppi", "rollout", "safety", "goal", "joint_limits", "stop", "manipulability",
         "posture", "tray_velocity", "orientation", "friction_cone", "friction_model", "nominal",
         "value_ensemble", "rolling", "braking"}


def controller_names() -> list[str]:
    return available_names("controllers")


def load_controller_spec(name_or_path: str | Path, *, mu: float | None = None, model: str | None = None,
                         lam: float | None = None, members: int | None = None,
                         weight: float | None = None) -> ControllerSpec:
    """Load ``config/controllers/<name>.yaml`` (or a path).

    Args:
        mu: overrides the friction model's nominal mu (the biased demonstrator's belief).
        model, lam, members, weight: override the value-ensemble term's model path, lambda, K and
            weight (note G_pess ~ mean_i G_i / lambda + log K for a large lambda, so the term's
            effective weight is about weight / lambda).

    Raises:
        NotFoundError: unknown controller (lists the available ones).
        ConfigError: naming the field and the file.
    """
    path = resolve_named("controller", "controllers", name_or_path)
    data = load_yaml(path)
    for key in data:
        if key not in KNOWN:
            raise ConfigError(f"unknown section; known: {', '.join(sorted(KNOWN))}",
                              path=path, field=str(key))
    f = Fields(data, path)

    def opt(cls: type, key: str) -> Any:
        if key not in data:
            return None
        cfg: Any = dataclass_from_mapping(cls, data[key], path, f"{key}.")
        return None if getattr(cfg, "weight", 1.0) == 0.0 else cfg

    nominal = dataclass_from_mapping(NominalObject, data.get("nominal"), path, "nominal.")
    if mu is not None:
        if not mu > 0:
            raise ConfigError(f"nominal mu must be > 0, got {mu}", field="nominal.mu", path=path)
        nominal = NominalObject(mu=mu, mass=nominal.mass)
    for k in ("mu", "mass"):
        v = getattr(nominal, k)
        if v is not None and not v > 0:
            raise ConfigError(f"must be > 0, got {v}", path=path, field=f"nominal.{k}")
    mppi = MPPIConfig.from_mapping(data.get("mppi") or {}, path, "mppi.")
    spec = ControllerSpec(
        name=path.stem,
        description=f.str("description", ""),
        mppi=mppi,
        rollout=dataclass_from_mapping(RolloutConfig, data.get("rollout"), path, "rollout."),
        safety=dataclass_from_mapping(SafetyConfig, data.get("safety"), path, "safety."),
        goal=dataclass_from_mapping(GoalCostConfig, data.get("goal"), path, "goal."),
        joint_limits=dataclass_from_mapping(JointLimitCostConfig, data.get("joint_limits"), path,
                                            "joint_limits."),
        stop=dataclass_from_mapping(StopCostConfig, data.get("stop"), path, "stop."),
        manipulability=opt(ManipulabilityCostConfig, "manipulability"),
        posture=opt(PostureCostConfig, "posture"),
        tray_velocity=opt(TrayVelocityCostConfig, "tray_velocity"),
        orientation=opt(OrientationCostConfig, "orientation"),
        friction_cone=opt(FrictionConeCostConfig, "friction_cone"),
        friction_model=dataclass_from_mapping(FrictionModelConfig, data.get("friction_model"), path,
                                              "friction_model."),
        nominal=nominal,
        value_ensemble=opt(ValueEnsembleCostConfig, "value_ensemble"),
        rolling=dataclass_from_mapping(RollingConfig, data.get("rolling"), path, "rolling."),
        braking=dataclass_from_mapping(BrakingConfig, data.get("braking"), path, "braking."),
        source=path,
    )
    ve = spec.value_ensemble
    overrides = model is not None or lam is not None or members is not None or weight is not None
    if ve is not None and overrides:
        ve = dataclasses.replace(ve, model=ve.model if model is None else model,
                                 lam=ve.lam if lam is None else lam,
                                 members=ve.members if members is None else members,
                                 weight=ve.weight if weight is None else weight)
        spec = dataclasses.replace(spec, value_ensemble=ve)
    if ve is not None:
        if not ve.weight > 0:
            raise ConfigError(f"weight must be > 0, got {ve.weight}", path=path, field="value_ensemble.weight")
        if not ve.lam > 0:
            raise ConfigError(f"lambda must be > 0, got {ve.lam}", path=path, field="value_ensemble.lam")
        if ve.members < 0:
            raise ConfigError(f"K must be >= 0 (0 = all), got {ve.members}", path=path,
                              field="value_ensemble.members")
    elif model or lam is not None or members is not None or weight is not None:
        raise ConfigError(f"controller '{path.stem}' has no value ensemble: model/lambda/K/weight do not apply",
                          path=path, field="value_ensemble")
    ro, br = spec.rolling, spec.braking
    if ro.commit_periods < 2:
        raise ConfigError(f"must be >= 2 (the running segment's two ends), got {ro.commit_periods}", path=path,
                          field="rolling.commit_periods")
    if not 0 <= ro.plan_periods < mppi.horizon:
        raise ConfigError(f"must be in [0, horizon {mppi.horizon}), got {ro.plan_periods}", path=path,
                          field="rolling.plan_periods")
    for name in ("acceleration_fraction", "jerk_fraction"):
        v = getattr(br, name)
        if not 0.0 < v <= 1.0:
            raise ConfigError(f"must be in (0, 1], got {v}", path=path, field=f"braking.{name}")
    if not 0.0 < br.mu <= 2.0:
        raise ConfigError(f"must be in (0, 2], got {br.mu}", path=path, field="braking.mu")
    if not spec.rollout.dt <= br.max_duration <= 10.0:
        raise ConfigError(f"must be in [rollout.dt, 10] s, got {br.max_duration}", path=path,
                          field="braking.max_duration")
    if spec.rollout.n_uniform > mppi.horizon:
        raise ConfigError(f"exceeds the horizon {mppi.horizon}", path=path, field="rollout.n_uniform")
    return spec
