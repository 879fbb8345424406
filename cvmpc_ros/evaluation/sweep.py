"""``cvmpc sweep``'s engine: a grid of ``cvmpc eval`` runs, one JSON per cell, resumable.

A sweep spec (YAML) has these sections::

    description: what the sweep measures           # optional
    eval:                                           # cvmpc eval's options (EvalConfig's fields)
      controller: cvmpc
      object: cube
      episodes: 20
      seed: 0
    collect:                                        # optional: cvmpc collect's options; a list of
      episodes: 50                                  #   such mappings labels all their bags together
      object: "{object}"                            # "{key}": the cell's value of eval key 'key'
      mu: 0.6
    label: {c_friction: 1.0}                        # optional: cvmpc label's options
    train: {obs: rot, ensemble: 100, seed: 0}       # optional: cvmpc train's options
    grid:                                           # every combination is one cell
      lam: [1, 5, 20]
      members: [10, 40, 80]
      train.obs: [full, rot]                        # a key of collect/label/train: 'section.key'

**Cells.** The cell of each combination of the grid's values is ``DIR/<key>=<value>_....json``
(the grid's keys in the spec's order), an eval JSON (:func:`~cvmpc_ros.evaluation.runner.eval_summary`)
plus a ``sweep`` entry (the cell's values and its full eval config). A cell file already in DIR
is skipped, after checking that it was made with the same settings; files are written atomically
(a temporary name, then a rename), so an interrupted cell has no file and is run again.

**Models.** With ``collect`` and ``train``, a cell whose controller has a value-ensemble term
gets its own model: the demonstrations are collected and labelled once per distinct
collect+label settings (``DIR/_data/<hash>/``), and a model is trained once per distinct
data+train settings (``DIR/_models/<hash>/``), the hash being that of the settings (sha256 of
their JSON; a controller, object or config file by its name and contents, :func:`file_identity`).
The training target follows the controller's term (value ensemble or one-step cost ensemble);
the observation set is ``train.obs`` or the controller's. A controller whose file
expects another observation set runs as a variant file beside the model (``base:`` the
controller, its ``value_ensemble.obs`` the model's).

**Execution.** Every episode of every pending cell is one task
(:func:`~cvmpc_ros.evaluation.runner.run_episode_task`): in this process (``workers`` 1), on a
process pool, or as Ray tasks (:mod:`cvmpc_ros.evaluation.engines`); the results are the same
on each, since an episode depends on its config, index and goal only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import re
import shutil
import string
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvmpc_ros.errors import ConfigError, CvmpcError, InputError
from cvmpc_ros.evaluation.metrics import EpisodeResult
from cvmpc_ros.evaluation.runner import EvalConfig
from cvmpc_ros.yamlio import load_yaml

SECTIONS = ("description", "eval", "collect", "label", "train", "grid")
#: EvalConfig fields a sweep sets itself (not a spec's)
_EVAL_RESERVED = frozenset({"workers", "trace_episodes"})
#: collect settings a sweep sets itself
_COLLECT_RESERVED = frozenset({"output_dir", "workers", "prefix"})
#: cvmpc train's options: name -> type ('obs' etc. as on its command line)
TRAIN_KEYS: dict[str, Any] = {"obs": str, "ensemble": int, "epochs": int, "gamma": float, "hidden": list,
                              "batch_size": int, "lr": float, "seed": int, "config": str, "threads": int}
#: settings that change how fast, not what: left out of the model hashes
_UNHASHED_TRAIN = frozenset({"threads"})
LABEL_KEYS: dict[str, Any] = {"source": str, "c_friction": float}
#: keys whose string values are files: a relative path (with a '/' or a .yaml suffix) is relative to the spec
_PATH_KEYS = frozenset({"controller", "object", "model", "config", "robot"})
_LOWER = {"episodes": ("ge", 1), "time_limit": ("gt", 0.0), "lam": ("gt", 0.0), "members": ("ge", 0),
          "weight": ("gt", 0.0), "mu": ("gt", 0.0), "mu_max": ("gt", 0.0), "seed": ("ge", 0),
          "ensemble": ("ge", 1), "epochs": ("ge", 1), "batch_size": ("ge", 1), "lr": ("gt", 0.0),
          "gamma": ("ge", 0.0), "c_friction": ("gt", 0.0), "threads": ("ge", 1)}


def _choices() -> dict[str, tuple[str, ...]]:
    from cvmpc_ros.learning.observations import OBS_SETS
    from sim_bridge.tracking import TRACKING_MODES

    return {"start": ("center", "left"), "tracking": TRACKING_MODES, "obs": OBS_SETS,
            "source": ("sim", "operator")}


def _field_types(cls: type, reserved: frozenset[str]) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.name not in reserved}  # type: ignore[arg-type]


def eval_keys() -> dict[str, Any]:
    """The spec's ``eval`` keys and their types: the fields of :class:`EvalConfig` (so a field added
    there is a sweep key too), less those the sweep sets."""
    return _field_types(EvalConfig, _EVAL_RESERVED)


def collect_keys() -> dict[str, Any]:
    from cvmpc_ros.demos.collect import CollectConfig

    return _field_types(CollectConfig, _COLLECT_RESERVED)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (module docstring)."""

    path: Path
    description: str
    eval: Mapping[str, Any]
    collect: tuple[Mapping[str, Any], ...]  #: empty: no demonstrations (cells use the controllers' models)
    label: Mapping[str, Any]
    train: Mapping[str, Any] | None  #: None: no training
    grid: tuple[tuple[str, tuple[Any, ...]], ...]  #: (key, values) in the spec's order

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)


@dataclass(frozen=True)
class Cell:
    """One combination of the grid's values."""

    name: str  #: the file stem
    values: Mapping[str, Any]  #: grid key -> value
    eval: Mapping[str, Any]  #: the eval settings (spec's eval with the cell's values)
    collect: tuple[Mapping[str, Any], ...]
    label: Mapping[str, Any]
    train: Mapping[str, Any] | None


def _check_value(v: Any, hint: Any, key: str, path: Path, field: str) -> Any:
    """``v`` checked against the type ``hint`` and the key's choices / lower bound."""
    args = typing.get_args(hint)
    if type(None) in args:
        if v is None:
            return None
        hint = next(a for a in args if a is not type(None))
    base = key.rpartition(".")[2]
    if hint is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"expected true/false, got {v!r}", path=path, field=field)
        return v
    if hint is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"expected an integer, got {v!r}", path=path, field=field)
    elif hint is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or v in (float("inf"), float("-inf")):
            raise ConfigError(f"expected a finite number, got {v!r}", path=path, field=field)
        v = float(v)
    elif hint is str or hint is Path:
        if not isinstance(v, str) or not v:
            raise ConfigError(f"expected a non-empty string, got {v!r}", path=path, field=field)
        choices = _choices().get(base)
        if choices is not None and v not in choices:
            raise ConfigError(f"'{v}' is not one of {', '.join(choices)}", path=path, field=field)
        return v
    elif hint is list:
        if not isinstance(v, list) or not v or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in v):
            raise ConfigError(f"expected a non-empty list of integers >= 1, got {v!r}", path=path, field=field)
        return list(v)
    else:
        raise ConfigError(f"a sweep cannot set this key (type {hint})", path=path, field=field)
    if base in _LOWER:
        op, lo = _LOWER[base]
        if (op == "ge" and not v >= lo) or (op == "gt" and not v > lo):
            raise ConfigError(f"must be {'>=' if op == 'ge' else '>'} {lo}, got {v}", path=path, field=field)
        if base == "gamma" and not v < 1.0:
            raise ConfigError(f"must be < 1, got {v}", path=path, field=field)
    return v


def _section_mapping(data: Mapping[str, Any], name: str, path: Path) -> Mapping[str, Any]:
    v = data.get(name)
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise ConfigError(f"expected a mapping, got {v!r}", path=path, field=name)
    return v


def _check_section(section: Mapping[str, Any], types: Mapping[str, Any], prefix: str, path: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in section.items():
        if key not in types:
            raise ConfigError(f"unknown key; known: {', '.join(sorted(types))}", path=path, field=f"{prefix}{key}")
        if isinstance(v, str) and "{" in v:  # a template, checked once filled in
            _template_keys(v, path, f"{prefix}{key}")
            out[str(key)] = v
            continue
        out[str(key)] = _check_value(v, types[key], str(key), path, f"{prefix}{key}")
    return out


def _template_keys(v: str, path: Path, field: str) -> list[str]:
    try:
        names = [name for _, name, _, _ in string.Formatter().parse(v) if name is not None]
    except ValueError as exc:
        raise ConfigError(f"bad template {v!r}: {exc}", path=path, field=field) from exc
    known = eval_keys()
    for n in names:
        if n not in known:
            raise ConfigError(f"template {v!r} names '{n}', not an eval key", path=path, field=field)
    return names


def _resolve_path(v: Any, key: str, spec_dir: Path) -> Any:
    """A relative file path of a path key, relative to the spec's directory; names stay names."""
    if key.rpartition(".")[2] not in _PATH_KEYS or not isinstance(v, str) or "{" in v:
        return v
    p = Path(v)
    if p.is_absolute() or not (p.suffix in (".yaml", ".yml") or p.parent != Path(".")):
        return v
    return str((spec_dir / p).resolve())


def load_sweep_spec(path: str | Path, data: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read and validate the sweep spec at ``path`` (or ``data``, said to come from ``path``).

    Every error is a one-line ConfigError naming the file and the key: unknown sections or keys,
    ill-typed values, empty grid lists, a grid key that is not a key of its section, and names
    (controllers, objects) that do not exist.
    """
    p = Path(path)
    raw = load_yaml(p) if data is None else data
    for key in raw:
        if key not in SECTIONS:
            raise ConfigError(f"unknown section; known: {', '.join(SECTIONS)}", path=p, field=str(key))
    desc = raw.get("description", "") or ""
    if not isinstance(desc, str):
        raise ConfigError(f"expected a string, got {desc!r}", path=p, field="description")
    ev = _check_section(_section_mapping(raw, "eval", p), eval_keys(), "eval.", p)
    craw = raw.get("collect")
    clist: list[Mapping[str, Any]]
    if craw is None:
        clist = []
    elif isinstance(craw, Mapping):
        clist = [craw]
    elif isinstance(craw, list) and craw and all(isinstance(c, Mapping) for c in craw):
        clist = list(craw)
    else:
        raise ConfigError("expected a mapping or a non-empty list of mappings", path=p, field="collect")
    ck = collect_keys()
    collect = tuple(_check_section(c, ck, f"collect[{i}]." if len(clist) > 1 else "collect.", p)
                    for i, c in enumerate(clist))
    label = _check_section(_section_mapping(raw, "label", p), LABEL_KEYS, "label.", p)
    train = (_check_section(_section_mapping(raw, "train", p), TRAIN_KEYS, "train.", p)
             if raw.get("train") is not None else None)
    if "train" in raw and raw["train"] is not None and not isinstance(raw["train"], Mapping):
        raise ConfigError("expected a mapping", path=p, field="train")
    if train is not None and not collect:
        raise ConfigError("a train section needs a collect section (the demonstrations to train on)",
                          path=p, field="train")
    if collect and train is None:
        raise ConfigError("a collect section needs a train section (what the demonstrations are for)",
                          path=p, field="collect")
    if train is not None and "model" in ev:
        raise ConfigError("the cells' models are trained here (train section): no eval.model", path=p,
                          field="eval.model")
    graw = raw.get("grid")
    if graw is None:
        graw = {}
    if not isinstance(graw, Mapping):
        raise ConfigError(f"expected a mapping of keys to lists, got {graw!r}", path=p, field="grid")
    grid: list[tuple[str, tuple[Any, ...]]] = []
    for key, values in graw.items():
        key = str(key)
        field = f"grid.{key}"
        section, _, name = key.rpartition(".")
        types = {"": eval_keys(), "collect": ck, "label": LABEL_KEYS, "train": TRAIN_KEYS}.get(section)
        if types is None or name not in types:
            raise ConfigError("not a key of eval (bare), collect., label. or train.", path=p, field=field)
        if (section == "collect" and not collect) or (section == "train" and train is None):
            raise ConfigError(f"the spec has no {section} section", path=p, field=field)
        if section == "label" and not collect:
            raise ConfigError("the spec has no collect section", path=p, field=field)
        if not isinstance(values, list) or not values:
            raise ConfigError("expected a non-empty list of values", path=p, field=field)
        checked = tuple(_check_value(v, types[name], name, p, f"{field}[{i}]") for i, v in enumerate(values))
        if len(set(map(repr, checked))) != len(checked):
            raise ConfigError("a value is listed twice", path=p, field=field)
        grid.append((key, checked))
    if "controller" not in ev and "controller" not in dict(grid):
        raise ConfigError("missing required key (in eval or grid)", path=p, field="eval.controller")
    spec = SweepSpec(path=p, description=desc, eval=ev, collect=collect, label=label, train=train,
                     grid=tuple(grid))
    cells(spec)  # names unique, templates filled, names of controllers and objects resolve
    return spec


def value_label(v: Any) -> str:
    """A grid value as reports and plots write it: floats by %g, object/controller files by their stem."""
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, str) and (v.endswith((".yaml", ".yml")) or "/" in v):
        return Path(v).stem
    return str(v)


def _value_text(v: Any) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]+", "-", value_label(v)).strip("-") or "-"


def cell_name(values: Mapping[str, Any]) -> str:
    """The file stem of a cell: ``key=value`` joined by ``_`` in the grid's order (``all`` for an
    empty grid); a path value by its stem, characters other than letters, digits, ``._+-`` as ``-``."""
    if not values:
        return "all"
    return "_".join(f"{k}={_value_text(v)}" for k, v in values.items())


def cells(spec: SweepSpec) -> list[Cell]:
    """Every cell of ``spec``, in grid order (the last key varies fastest)."""
    spec_dir = spec.path.resolve().parent
    out: list[Cell] = []
    keys = spec.keys
    for combo in itertools.product(*(vals for _, vals in spec.grid)):
        values = dict(zip(keys, combo, strict=True))
        ev = {"object": "cube", **{k: _resolve_path(v, k, spec_dir) for k, v in spec.eval.items()}}
        collect = [{k: _resolve_path(v, k, spec_dir) for k, v in c.items()} for c in spec.collect]
        label = dict(spec.label)
        train = None if spec.train is None else {k: _resolve_path(v, k, spec_dir) for k, v in spec.train.items()}
        for key, v in values.items():
            section, _, name = key.rpartition(".")
            v = _resolve_path(v, name, spec_dir)
            if section == "":
                ev[name] = v
            elif section == "collect":
                for c in collect:
                    c[name] = v
            elif section == "label":
                label[name] = v
            elif train is not None:
                train[name] = v
        collect = [{k: _fill(v, ev, spec.path, f"collect.{k}") for k, v in c.items()} for c in collect]
        if train is not None:
            train = {k: _fill(v, ev, spec.path, f"train.{k}") for k, v in train.items()}
        out.append(Cell(name=cell_name(values), values=values, eval=ev, collect=tuple(collect), label=label,
                        train=train))
    seen: dict[str, Cell] = {}
    for cell in out:
        if cell.name in seen:
            raise ConfigError(f"two cells share the name '{cell.name}' (values {dict(seen[cell.name].values)} and "
                              f"{dict(cell.values)})", path=spec.path, field="grid")
        seen[cell.name] = cell
    _check_names(spec, out)
    return out


def _fill(v: Any, ev: Mapping[str, Any], path: Path, field: str) -> Any:
    if not isinstance(v, str) or "{" not in v:
        return v
    names = _template_keys(v, path, field)
    missing = [n for n in names if ev.get(n) is None]
    if missing:
        raise ConfigError(f"template {v!r}: eval key '{missing[0]}' is not set", path=path, field=field)
    return v.format(**{n: ev[n] for n in names})


def _check_names(spec: SweepSpec, cs: Sequence[Cell]) -> None:
    """Every controller and object a cell names exists, and the controllers take its overrides."""
    from cvmpc_ros.control.spec import load_controller_spec
    from cvmpc_ros.objects import load_object

    done: set[str] = set()

    def check(field: str, fn: Callable[..., Any], *args: Any, **kw: Any) -> None:
        what = f"{fn.__name__}:{args}:{sorted(kw.items())}"
        if what in done:
            return
        try:
            fn(*args, **kw)
        except CvmpcError as exc:
            raise ConfigError(str(exc), path=spec.path, field=field) from exc
        done.add(what)

    for c in cs:
        ev = c.eval
        check("eval.object", load_object, ev.get("object", "cube"))
        if ev.get("robot") is not None:
            from cvmpc_ros.robot.config import load_robot_config

            check("eval.robot", load_robot_config, ev["robot"])
        check("eval.controller", load_controller_spec, ev["controller"], model=ev.get("model"),
              **{k: ev.get(k) for k in ("mu", "lam", "members", "weight")})
        for co in c.collect:
            check("collect.object", load_object, co.get("object", "cube"))
            check("collect.controller", load_controller_spec, co.get("controller", "mpc-friction"), mu=co.get("mu"))


# --- models --------------------------------------------------------------------------------------

def settings_hash(settings: Any) -> str:
    """The first 12 hex digits of the sha256 of ``settings`` as canonical JSON."""
    blob = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def file_identity(kind: str, value: Any) -> Any:
    """What a named or path-given controller / object / config stands for in a settings hash: its
    name (a path's stem) and the sha256 of its contents — for a controller, of the file merged onto
    its bases — so the hash does not depend on where the checkout lies and changes with the file."""
    if not isinstance(value, str):
        return value
    from cvmpc_ros.paths import resolve_named

    try:
        if kind == "controller":
            from cvmpc_ros.control.spec import _read

            content: Any = _read(resolve_named("controller", "controllers", value))[0]
        elif kind == "object":
            content = load_yaml(resolve_named("object", "objects", value))
        else:
            content = load_yaml(value)
    except CvmpcError:
        return value
    return {"name": Path(value).stem, "sha256": settings_hash(content)}


def _hashable(settings: Mapping[str, Any]) -> dict[str, Any]:
    return {k: file_identity(k, v) if k in ("controller", "object", "config") else v for k, v in settings.items()}


@dataclass(frozen=True)
class ModelPlan:
    """What a cell's model is trained from, and where it goes."""

    data_key: str
    data_settings: Mapping[str, Any]
    model_key: str
    train: Mapping[str, Any]  #: cvmpc train's options, with the target
    obs: str


def model_plan(cell: Cell) -> ModelPlan | None:
    """The model ``cell`` needs (None: its controller has no value-ensemble term or the spec trains none)."""
    if cell.train is None:
        return None
    from cvmpc_ros.control.spec import load_controller_spec

    ve = load_controller_spec(cell.eval["controller"]).value_ensemble
    if ve is None:
        return None
    data_settings = {"collect": [dict(c) for c in cell.collect], "label": dict(cell.label)}
    data_key = settings_hash({"collect": [_hashable(c) for c in cell.collect], "label": dict(cell.label)})
    obs = str(cell.train.get("obs", ve.obs or "rot"))
    train = {**{k: v for k, v in cell.train.items()}, "obs": obs,
             "target": "value" if ve.kind == "value_ensemble" else "cost"}
    hashed = _hashable({k: v for k, v in train.items() if k not in _UNHASHED_TRAIN})
    return ModelPlan(data_key=data_key, data_settings=data_settings,
                     model_key=settings_hash({"data": data_key, "train": hashed}), train=train, obs=obs)


def _cli(argv: list[str]) -> None:
    """Run a cvmpc subcommand in this process; its CvmpcError propagates."""
    from cvmpc_ros.cli.main import build_parser

    args = build_parser().parse_args(argv)
    rc = int(args.func(args) or 0)
    if rc != 0:
        raise InputError(f"cvmpc {' '.join(argv)} exited with {rc}")


def _fresh(d: Path) -> Path:
    partial = d.with_name(d.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    return partial


def ensure_dataset(out: Path, plan: ModelPlan, workers: int, log: Callable[[str], None]) -> Path:
    """The labelled dataset of ``plan`` in ``out/_data/<key>/`` (collected and labelled unless there)."""
    from cvmpc_ros.demos.collect import CollectConfig, run_collect

    d = out / "_data" / plan.data_key
    ds = d / "dataset.npz"
    if ds.is_file():
        return ds
    if d.exists():  # an interrupted collection: begin again
        shutil.rmtree(d)
    d.mkdir(parents=True)
    bag_dirs = []
    for i, c in enumerate(plan.data_settings["collect"]):
        bags = d / f"bags_{i}"
        cfg = CollectConfig(output_dir=bags, workers=workers, **c)
        log(f"collect [{plan.data_key}] {i + 1}/{len(plan.data_settings['collect'])}: {cfg.episodes} episodes, "
            f"{cfg.object}, start {cfg.start}, seed {cfg.seed}, demonstrator {cfg.controller} mu {cfg.mu}")
        n = 0

        def progress(ep: Any, total: int = cfg.episodes) -> None:
            nonlocal n
            n += 1
            log(f"  demonstration {n}/{total}: {'ok' if ep.success else ep.failure or 'failed'}, "
                f"slip {ep.slip_m * 1e3:.1f} mm")

        run_collect(cfg, progress)
        bag_dirs.append(str(bags))
    label = plan.data_settings["label"]
    partial = d / "dataset.partial.npz"
    argv = ["label", *bag_dirs, "-o", str(partial), "--force"]
    if "source" in label:
        argv += ["--source", str(label["source"])]
    if "c_friction" in label:
        argv += ["--c-friction", repr(float(label["c_friction"]))]
    _cli(argv)
    (d / "settings.json").write_text(json.dumps(plan.data_settings, indent=1))
    os.replace(partial, ds)  # the dataset's presence marks the collection complete
    return ds


def ensure_model(out: Path, plan: ModelPlan, workers: int, log: Callable[[str], None]) -> Path:
    """The trained model of ``plan`` in ``out/_models/<key>/`` (trained unless there)."""
    d = out / "_models" / plan.model_key
    if (d / "model.json").is_file():
        return d
    ds = ensure_dataset(out, plan, workers, log)
    tmp = _fresh(d)
    t = plan.train
    argv = ["train", str(ds), "-o", str(tmp), "--obs", plan.obs, "--target", str(t["target"]), "--quiet"]
    flags = {"ensemble": "--ensemble", "epochs": "--epochs", "gamma": "--gamma", "batch_size": "--batch-size",
             "lr": "--lr", "seed": "--seed", "config": "--config", "threads": "--threads"}
    for k, flag in flags.items():
        if k in t:
            argv += [flag, str(t[k])]
    if "hidden" in t:
        argv += ["--hidden", *map(str, t["hidden"])]
    log(f"train [{plan.model_key}] on data {plan.data_key}: {' '.join(argv[3:])}")
    _cli(argv)
    (tmp / "settings.json").write_text(json.dumps({"data": plan.data_key, "train": dict(t)}, indent=1))
    os.replace(tmp, d)
    return d


def controller_for_model(model_dir: Path, controller: str, obs: str) -> str:
    """``controller``, or a variant file in ``model_dir`` whose value ensemble observes ``obs``
    when ``controller``'s file expects another set."""
    from cvmpc_ros.control.spec import load_controller_spec
    from cvmpc_ros.paths import resolve_named

    ve = load_controller_spec(controller).value_ensemble
    if ve is None or not ve.obs or ve.obs == obs:
        return controller
    base = resolve_named("controller", "controllers", controller).resolve()
    variant = model_dir / f"controller-{base.stem}.yaml"
    if not variant.is_file():
        tmp = variant.with_suffix(".tmp")
        tmp.write_text(f"description: {base.stem} on a model observing {obs} (written by cvmpc sweep)\n"
                       f"base: {base}\nvalue_ensemble: {{obs: {obs}}}\n")
        os.replace(tmp, variant)
    return str(variant)


# --- running -------------------------------------------------------------------------------------

@dataclass
class CellOutcome:
    cell: Cell
    path: Path
    summary: dict[str, Any]
    ran: bool  #: False: the file was already there


@dataclass
class SweepResult:
    spec: SweepSpec
    out: Path
    outcomes: list[CellOutcome]

    @property
    def ran(self) -> list[str]:
        return [o.cell.name for o in self.outcomes if o.ran]


def cell_config(cell: Cell, episodes: int | None, workers: int, model: str | None = None,
                controller: str | None = None) -> EvalConfig:
    ev = dict(cell.eval)
    if episodes is not None:
        ev["episodes"] = episodes
    if model is not None:
        ev["model"] = model
    if controller is not None:
        ev["controller"] = controller
    return EvalConfig(workers=workers, trace_episodes=0, **ev)


def _config_json(cfg: EvalConfig) -> dict[str, Any]:
    d = dataclasses.asdict(cfg)
    d.pop("workers", None)
    return d


def write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def run_sweep(spec: SweepSpec, out: str | Path, *, episodes: int | None = None, workers: int = 1,
              ray_address: str | None = None, use_ray: bool = False, cache: str | Path | None = None,
              on_episode: Callable[[Cell, int, EpisodeResult], None] | None = None,
              on_cell: Callable[[CellOutcome, int, int], None] | None = None,
              log: Callable[[str], None] = print) -> SweepResult:
    """Run every cell of ``spec`` that ``out`` does not hold yet (module docstring).

    Args:
        episodes: overrides every cell's episode count.
        workers: processes of the local pool, or the CPUs of a local Ray instance.
        use_ray / ray_address: episodes as Ray tasks, on a local instance (no address) or a cluster.
        cache: where the demonstrations and models go (``_data/``, ``_models/``; default ``out``):
            sweeps that share it share every collection and model of the same settings.
        on_episode: called as each episode finishes; on_cell(outcome, k, n) as each cell is
            written (or found), k of n cells.
    """
    from cvmpc_ros.evaluation.engines import make_engine
    from cvmpc_ros.evaluation.runner import episode_goals, eval_summary

    if episodes is not None and episodes < 1:
        raise InputError("--episodes must be >= 1")
    if workers < 1:
        raise InputError("--workers must be >= 1")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    store = out if cache is None else Path(cache)
    all_cells = cells(spec)
    n = len(all_cells)
    outcomes: dict[str, CellOutcome] = {}
    pending: list[tuple[Cell, EvalConfig, list[list[float]]]] = []
    for k, cell in enumerate(all_cells):
        path = out / f"{cell.name}.json"
        plan = model_plan(cell)
        if path.is_file():
            summary = _read_cell(path)
            if plan is None:  # the settings can be checked without training the model
                _check_same(path, summary, cell_config(cell, episodes, workers))
            else:
                _check_same(path, summary, None, cell=cell, episodes=episodes)
            outcomes[cell.name] = CellOutcome(cell, path, summary, ran=False)
            if on_cell is not None:
                on_cell(outcomes[cell.name], k + 1, n)
            continue
        model = ctrl = None
        if plan is not None:
            mdir = ensure_model(store, plan, workers, log)
            model, ctrl = str(mdir.resolve()), controller_for_model(mdir, cell.eval["controller"], plan.obs)
        cfg = cell_config(cell, episodes, workers, model, ctrl)
        pending.append((cell, cfg, [g.tolist() for g in episode_goals(cfg)]))
    if pending:
        tasks = [(ci, cfg, i, goal) for ci, (_, cfg, goals) in enumerate(pending) for i, goal in enumerate(goals)]
        results: dict[int, dict[int, EpisodeResult]] = {ci: {} for ci in range(len(pending))}
        log(f"sweep {spec.path.name}: {len(pending)} of {n} cells to run ({len(tasks)} episodes), "
            f"{n - len(pending)} already in {out}")
        with make_engine(workers, use_ray=use_ray, ray_address=ray_address) as engine:
            for ci, i, res in engine.run([(ci, cfg, i, goal) for ci, cfg, i, goal in tasks]):
                cell, cfg, goals = pending[ci]
                results[ci][i] = res
                if on_episode is not None:
                    on_episode(cell, i, res)
                if len(results[ci]) == len(goals):
                    eps = [results[ci][j] for j in range(len(goals))]
                    summary = eval_summary(cfg, eps)
                    summary["sweep"] = {"cell": cell.name, "values": dict(cell.values), "config": _config_json(cfg),
                                        "spec": str(spec.path)}
                    path = out / f"{cell.name}.json"
                    write_json_atomic(path, summary)
                    outcomes[cell.name] = CellOutcome(cell, path, summary, ran=True)
                    if on_cell is not None:
                        on_cell(outcomes[cell.name], len(outcomes), n)
    return SweepResult(spec=spec, out=out, outcomes=[outcomes[c.name] for c in all_cells])


def _read_cell(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable cell JSON ({exc}); delete it to run the cell again") from exc
    if not isinstance(data, dict) or "episodes" not in data or "sweep" not in data:
        raise InputError(f"{path}: not a cell of cvmpc sweep; delete it or choose another --out")
    return data


def _check_same(path: Path, summary: Mapping[str, Any], cfg: EvalConfig | None, *, cell: Cell | None = None,
                episodes: int | None = None) -> None:
    """A cell file found in DIR was made with the cell's settings (else an InputError)."""
    have = summary["sweep"].get("config", {})
    if cfg is not None:
        want = _config_json(cfg)
    else:  # a trained model: its path and the controller variant are DIR's own; compare the rest
        assert cell is not None
        want = {k: v for k, v in _config_json(cell_config(cell, episodes, 1)).items()
                if k not in ("model", "controller")}
        have = {k: v for k, v in have.items() if k in want}
    want = json.loads(json.dumps(want))
    # a setting added to EvalConfig after the cell was written: the cell ran with its default
    defaults = json.loads(json.dumps({f.name: f.default for f in dataclasses.fields(EvalConfig)
                                      if f.default is not dataclasses.MISSING}))
    have = {**{k: defaults[k] for k in want if k not in have and k in defaults}, **have}
    if have != want:
        diff = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
        raise InputError(f"{path} was made with other settings ({', '.join(diff)}); delete it or choose "
                         "another --out")


def cell_stats(summary: Mapping[str, Any]) -> dict[str, Any]:
    """Success count, rate, its 95 % Wilson interval and the median time to goal of an eval JSON."""
    from cvmpc_ros.evaluation.runner import summary_distribution
    from cvmpc_ros.evaluation.stats import wilson_interval

    eps = summary["episodes"]
    k = sum(1 for e in eps if e["success"])
    lo, hi = wilson_interval(k, len(eps))
    return {"n": len(eps), "successes": k, "rate": k / len(eps) if eps else float("nan"), "ci95": [lo, hi],
            "time_median_s": summary_distribution(dict(summary))["time_s_median"]}


def summary_table(result: SweepResult) -> list[str]:
    """The sweep's cells as aligned text lines: success with its 95 % interval, median time."""
    rows = [("cell", "episodes", "success [95 % CI]", "median time [s]")]
    for o in result.outcomes:
        s = cell_stats(o.summary)
        t = s["time_median_s"]
        rows.append((o.cell.name, str(s["n"]),
                     f"{100 * s['rate']:5.1f} % [{100 * s['ci95'][0]:5.1f}, {100 * s['ci95'][1]:5.1f}]",
                     "-" if t != t else f"{t:.2f}"))
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    return ["  ".join(c.ljust(w[i]) if i == 0 else c.rjust(w[i]) for i, c in enumerate(r)) for r in rows]
