"""Named controller configurations (``config/controllers/<name>.yaml``) as typed specs.

A controller file has these sections, each optional (an absent one takes its defaults):

* ``description``; ``mppi`` (:class:`~cvmpc_ros.mpc.optimizer.MPPIConfig`); ``rollout`` (the
  horizon's step schedule); ``safety`` (the filter of every command); ``rolling`` and ``braking``
  (the sent trajectory and its stop); ``friction_model`` and ``nominal`` (the friction-cone
  term's contact model and the object properties it believes, e.g. ``nominal: {mu: 0.6}``: the
  biased demonstrator);
* the cost terms that are always on: ``goal``, ``joint_limits``, ``stop``;
* the optional cost terms: ``manipulability``, ``posture``, ``tray_velocity``, ``orientation``,
  ``friction_cone``, ``value_ensemble`` (every ``X | None`` field of :class:`ControllerSpec`). A
  term is on when its section is present, unless it says ``enabled: false``; a term that is on
  with all of its weights (the fields ``weight`` and ``*_weight``) 0 is an error, since it would
  cost nothing;
* ``approach_guide``: on when present (like an optional term): near the goal one of the
  optimizer's guide particles follows the goal cost's approach profile
  (:mod:`cvmpc_ros.control.approach_guide`); it needs ``mppi.guide_particles`` >= 1.

**Base files.** ``base: <file>`` makes the file extend another one: a bare name is
``config/controllers/<name>.yaml`` (a shipped controller, or ``_base``, the settings every shipped
controller shares), a path is relative to the file. The file is deep-merged onto its base (which
may have a base itself): a mapping merges key by key, any other value replaces the base's, and
``enabled: false`` turns off a term of the base. Files whose name starts with ``_`` are bases,
not controllers (:func:`controller_names` leaves them out).

**Checks.** Every number is checked against its field's range (:func:`~cvmpc_ros.yamlio.ranged`,
declared next to the field), then the fields that depend on each other (:func:`_check_consistency`).
Unknown sections or fields, ill-typed values and values out of range are ConfigErrors naming the
field and the file the value came from (the controller's or one of its bases).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvmpc_ros.control.approach_guide import ApproachGuideConfig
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
from cvmpc_ros.paths import available_names, config_dir, resolve_named
from cvmpc_ros.yamlio import Fields, check_ranges, dataclass_from_mapping, load_yaml, ranged


@dataclass(frozen=True)
class RolloutConfig:
    dt: float = ranged(0.02, gt=0.0)  #: [s] control period = first step of the horizon
    #: [-] steps of length dt before the steps grow (>= 1: the first step is the control period)
    n_uniform: int = ranged(10, ge=1)
    dt_max: float = ranged(0.1, gt=0.0)  #: [s] length of the last step (>= dt: the steps grow)
    #: [rad] re-start rollouts from the measured q beyond this (0: at every step)
    reanchor_tolerance: float = ranged(0.05, ge=0.0)
    #: [m] rho of the tray-space sampling basis (``mppi.shaped_noise``, PandaRollout.noise_basis): a
    #: unit coordinate is 1 m/s^2 of tray acceleration or 1/rho rad/s^2 of angular acceleration
    basis_radius: float = ranged(0.5, gt=0.0, le=5.0)
    #: [m] damping of the basis' pseudo-inverse (bounded joint accelerations near singular poses)
    basis_damping: float = ranged(0.05, gt=0.0, le=1.0)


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
    approach_guide: ApproachGuideConfig | None = None  #: the approach particle near the goal
    rolling: RollingConfig = dataclasses.field(default_factory=RollingConfig)  #: committed / planned knots
    braking: BrakingConfig = dataclasses.field(default_factory=BrakingConfig)  #: every message's stop
    source: Path | None = None


#: the sections of a file that are no config dataclass
_OTHER = {"base", "description", "mppi"}
#: a cost term's weights: the fields ``weight`` and ``*_weight``
_WEIGHT = "weight"


@functools.cache
def spec_sections() -> dict[str, tuple[type, bool]]:
    """Section name -> (its config dataclass, whether it is an optional term: an ``X | None``
    field of :class:`ControllerSpec`), for every section but ``description`` and ``mppi``."""
    out: dict[str, tuple[type, bool]] = {}
    for name, hint in typing.get_type_hints(ControllerSpec).items():
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) == 1 and len(typing.get_args(hint)) == 2
        cls = args[0] if optional else hint
        if name not in _OTHER and dataclasses.is_dataclass(cls) and isinstance(cls, type):
            out[name] = (cls, optional)
    return out


def controller_names() -> list[str]:
    return available_names("controllers")


# --- reading a file and its bases -------------------------------------------------------------

def _resolve_base(value: Any, path: Path) -> Path:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"expected a file name, got {value!r}", path=path, field="base")
    p = Path(value)
    if p.suffix in (".yaml", ".yml") or p.parent != Path("."):
        target = p if p.is_absolute() else path.parent / p
    else:
        target = config_dir() / "controllers" / f"{value}.yaml"
    if not target.is_file():
        raise ConfigError(f"the base file {target} does not exist", path=path, field="base")
    return target


def _mark(value: Any, name: str, path: Path, origins: dict[str, Path]) -> None:
    """Record ``path`` as the origin of ``name`` and of every key beneath it."""
    origins[name] = path
    if isinstance(value, Mapping):
        for k, v in value.items():
            _mark(v, f"{name}.{k}", path, origins)


def _merge(base: Mapping[str, Any], over: Mapping[str, Any], path: Path, origins: dict[str, Path],
           prefix: str = "") -> dict[str, Any]:
    """``over`` (from ``path``) deep-merged onto ``base``; ``origins`` follows the replaced keys."""
    out = dict(base)
    for k, v in over.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v, path, origins, name + ".")
            origins[name] = path
        else:
            for o in [o for o in origins if o.startswith(name + ".")]:
                del origins[o]
            out[k] = v
            _mark(v, name, path, origins)
    return out


def _read(path: Path, chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], dict[str, Path]]:
    """The file at ``path`` merged onto its bases, and the file each (dotted) key came from."""
    data = load_yaml(path)
    if path.resolve() in chain:
        raise ConfigError(f"the bases form a cycle: {' -> '.join(str(c) for c in chain)} -> {path}",
                          path=chain[-1], field="base")
    if "base" not in data:
        origins: dict[str, Path] = {}
        for k, v in data.items():
            _mark(v, str(k), path, origins)
        return data, origins
    base_path = _resolve_base(data.pop("base"), path)
    base, origins = _read(base_path, (*chain, path.resolve()))
    return _merge(base, data, path, origins), origins


def _origin(field: str | None, origins: Mapping[str, Path], default: Path) -> Path:
    """The file the value of ``field`` (``a.b``, ``a.b[2]``) came from: that of the field or of
    its nearest enclosing section that some file set; ``default`` for a default value."""
    name = (field or "").split("[")[0]
    while name:
        if name in origins:
            return origins[name]
        name = name.rpartition(".")[0]
    return default


# --- the spec ---------------------------------------------------------------------------------

def _weights(cfg: Any) -> dict[str, float]:
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
            if f.name == _WEIGHT or f.name.endswith("_" + _WEIGHT)}


def _section(key: str, cls: type, optional: bool, data: Mapping[str, Any], path: Path) -> Any:
    """The config of section ``key`` (None: an optional term that is absent or not enabled)."""
    if key not in data:
        return None if optional else cls()
    raw = data[key]
    if not isinstance(raw, Mapping):
        hint = "{} for the defaults" + (", enabled: false to turn the term off" if optional else "")
        raise ConfigError(f"expected a mapping ({hint}), got {raw!r}", path=path, field=key)
    raw = dict(raw)
    enabled = raw.pop("enabled", True) if optional else True
    if not isinstance(enabled, bool):
        raise ConfigError(f"expected true/false, got {enabled!r}", path=path, field=f"{key}.enabled")
    if not optional and "enabled" in raw:
        raise ConfigError(f"'{key}' is always on: it has no 'enabled'", path=path, field=f"{key}.enabled")
    cfg: Any = dataclass_from_mapping(cls, raw, path, f"{key}.")
    if not enabled:
        return None
    weights = _weights(cfg)
    if weights and not any(weights.values()):
        fix = "use enabled: false to turn it off" if optional else "the term is always on"
        raise ConfigError(f"all weights are 0 ({', '.join(weights)}): the term would cost nothing; {fix}",
                          path=path, field=key)
    return cfg


def _check_consistency(spec: ControllerSpec, path: Path) -> None:
    """The fields that depend on each other (each field's own range is checked at load)."""
    ro, mppi = spec.rollout, spec.mppi
    if ro.n_uniform > mppi.horizon:
        raise ConfigError(f"exceeds the horizon {mppi.horizon}", path=path, field="rollout.n_uniform")
    if ro.dt_max < ro.dt:
        raise ConfigError(f"must be >= rollout.dt {ro.dt} (the steps grow), got {ro.dt_max}", path=path,
                          field="rollout.dt_max")
    if not math.isclose(spec.safety.dt, ro.dt, rel_tol=1e-9):
        raise ConfigError(f"must equal rollout.dt {ro.dt}, the control period the filter's knots are on, "
                          f"got {spec.safety.dt}", path=path, field="safety.dt")
    if spec.rolling.plan_periods >= mppi.horizon:
        raise ConfigError(f"must be in [0, horizon {mppi.horizon}), got {spec.rolling.plan_periods}", path=path,
                          field="rolling.plan_periods")
    if spec.approach_guide is not None and mppi.guide_particles < 1:
        raise ConfigError("must be >= 1 while the section approach_guide is on (the guide is one of them); "
                          "add guide particles or turn it off (approach_guide: {enabled: false})", path=path,
                          field="mppi.guide_particles")
    if spec.braking.max_duration < ro.dt:
        raise ConfigError(f"must be in [rollout.dt, 10] s, got {spec.braking.max_duration}", path=path,
                          field="braking.max_duration")


def load_controller_spec(name_or_path: str | Path, *, mu: float | None = None, model: str | None = None,
                         lam: float | None = None, members: int | None = None,
                         weight: float | None = None) -> ControllerSpec:
    """Load ``config/controllers/<name>.yaml`` (or a path) merged onto its bases (module docstring).

    Args:
        mu: overrides the friction model's nominal mu (the biased demonstrator's belief).
        model, lam, members, weight: override the value-ensemble term's model path, lambda, K and
            weight (note G_pess ~ mean_i G_i / lambda + log K for a large lambda, so the term's
            effective weight is about weight / lambda).

    Raises:
        NotFoundError: unknown controller (lists the available ones).
        ConfigError: naming the field and the file the value came from.
    """
    path = resolve_named("controller", "controllers", name_or_path)
    data, origins = _read(path)
    try:
        spec = _build(path, data)
    except ConfigError as exc:
        where = _origin(exc.field, origins, path)
        if where == exc.path:
            raise
        raise ConfigError(exc.message, path=where, field=exc.field) from exc
    return _override(spec, path, mu=mu, model=model, lam=lam, members=members, weight=weight)


def _build(path: Path, data: Mapping[str, Any]) -> ControllerSpec:
    sections = spec_sections()
    known = _OTHER | set(sections)
    for key in data:
        if key not in known:
            raise ConfigError(f"unknown section; known: {', '.join(sorted(known))}", path=path, field=str(key))
    f = Fields(data, path)
    mppi = data.get("mppi", {})
    if not isinstance(mppi, Mapping):
        raise ConfigError(f"expected a mapping, got {mppi!r}", path=path, field="mppi")
    spec = ControllerSpec(
        name=path.stem,
        description=f.str("description", ""),
        mppi=MPPIConfig.from_mapping(mppi, path, "mppi."),
        source=path,
        **{key: _section(key, cls, optional, data, path) for key, (cls, optional) in sections.items()},
    )
    _check_consistency(spec, path)
    return spec


def _override(spec: ControllerSpec, path: Path, *, mu: float | None, model: str | None, lam: float | None,
              members: int | None, weight: float | None) -> ControllerSpec:
    """``spec`` with the caller's overrides (checked like the file's values)."""
    if mu is not None:
        if not mu > 0:
            raise ConfigError(f"nominal mu must be > 0, got {mu}", field="nominal.mu", path=path)
        spec = dataclasses.replace(spec, nominal=dataclasses.replace(spec.nominal, mu=mu))
    ve = spec.value_ensemble
    if model is None and lam is None and members is None and weight is None:
        return spec
    if ve is None:
        raise ConfigError(f"controller '{path.stem}' has no value ensemble: model/lambda/K/weight do not apply",
                          path=path, field="value_ensemble")
    ve = dataclasses.replace(ve, model=ve.model if model is None else model,
                             lam=ve.lam if lam is None else lam,
                             members=ve.members if members is None else members,
                             weight=ve.weight if weight is None else weight)
    if not ve.weight > 0:
        raise ConfigError(f"weight must be > 0, got {ve.weight}", path=path, field="value_ensemble.weight")
    if not ve.lam > 0:
        raise ConfigError(f"lambda must be > 0, got {ve.lam}", path=path, field="value_ensemble.lam")
    if ve.members < 0:
        raise ConfigError(f"K must be >= 0 (0 = all), got {ve.members}", path=path, field="value_ensemble.members")
    check_ranges(ve, path, "value_ensemble.")
    return dataclasses.replace(spec, value_ensemble=ve)
