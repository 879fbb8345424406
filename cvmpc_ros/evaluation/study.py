"""``cvmpc study``: the paper's experiments as sweeps (``config/studies/*.yaml``), their results
beside the paper's numbers in ``docs/study/NAME.json`` and ``docs/study.md``.

A study file::

    title: "Observation sets (paper Tab. III / IV)"
    description: what is measured and how it maps onto the paper   # optional
    sweeps:                       # one or more sweep specs (cvmpc_ros/evaluation/sweep.py), by name
      main: {eval: ..., collect: ..., train: ..., grid: ...}
    paired: controller            # optional: a grid key; cells that differ only in it ran the same
                                  #   goals and are compared pairwise (exact McNemar) to its first value
    paper:
      note: "the paper's claim, in words"
      source: "Tab. III"
      cells:                      # optional: the paper's number of single cells
        - {sweep: main, values: {train.obs: rot, start: center}, success: 100.0}
      claims:                     # optional: the claims, checked on our cells (cvmpc_ros/evaluation/claims.py)
        - {text: "rot succeeds from the training start", check: {kind: at_least, cell: {train.obs: rot}, success: 95}}

Every table of ``docs/study.md`` is made by :func:`write_report` from the JSONs and the studies'
``paper.claims`` (each checked on the JSONs' cells, :mod:`cvmpc_ros.evaluation.claims`), so
``cvmpc study --report`` regenerates the whole page.
"""

from __future__ import annotations

import copy
import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvmpc_ros.errors import ConfigError, InputError, NotFoundError
from cvmpc_ros.evaluation.claims import (
    NOT_REPRODUCED,
    NOT_RUN,
    REPRODUCED,
    Claim,
    describe,
    evaluate,
    parse_claims,
)
from cvmpc_ros.evaluation.metrics import EpisodeResult
from cvmpc_ros.evaluation.sweep import (
    SweepSpec,
    cell_name,
    cell_stats,
    cells,
    load_sweep_spec,
    run_sweep,
    summary_table,
    value_label,
    write_json_atomic,
)
from cvmpc_ros.yamlio import load_yaml

STUDY_KEYS = ("title", "description", "sweeps", "paired", "paper")
PAPER_KEYS = ("note", "source", "cells", "claims")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


@dataclass(frozen=True)
class PaperCell:
    sweep: str
    values: Mapping[str, Any]
    success: float | None  #: [%]
    text: str  #: what the paper says, when not a single number


@dataclass(frozen=True)
class Study:
    name: str
    path: Path
    title: str
    description: str
    sweeps: tuple[tuple[str, SweepSpec], ...]
    paired: str | None
    paper_note: str
    paper_source: str
    paper_cells: tuple[PaperCell, ...]
    claims: tuple[Claim, ...] = ()


def studies_dir() -> Path:
    from cvmpc_ros.paths import config_dir

    return config_dir() / "studies"


def study_names() -> list[str]:
    return sorted(p.stem for p in studies_dir().glob("*.yaml"))


def resolve_study(name_or_path: str | Path) -> Path:
    """A study YAML: a path, or ``config/studies/<name>.yaml``."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.parent != Path("."):
        if p.is_file():
            return p
        raise NotFoundError("study", str(p), study_names())
    c = studies_dir() / f"{p.name}.yaml"
    if c.is_file():
        return c
    raise NotFoundError("study", str(name_or_path), study_names())


def scale_episodes(data: Mapping[str, Any], scale: float) -> dict[str, Any]:
    """A sweep's data with every episode count (eval's and grid values of ``episodes``) times
    ``scale``, rounded, at least 1."""
    d = copy.deepcopy(dict(data))
    if scale == 1.0:
        return d

    def sc(v: Any) -> Any:
        return max(1, round(v * scale)) if isinstance(v, int) and not isinstance(v, bool) else v

    if isinstance(d.get("eval"), dict) and "episodes" in d["eval"]:
        d["eval"]["episodes"] = sc(d["eval"]["episodes"])
    if isinstance(d.get("grid"), dict) and isinstance(d["grid"].get("episodes"), list):
        d["grid"]["episodes"] = [sc(v) for v in d["grid"]["episodes"]]
    return d


def load_study(name_or_path: str | Path, episodes_scale: float = 1.0, *, with_claims: bool = True) -> Study:
    """Read and validate a study (module docstring); errors name the file and the key.
    ``with_claims`` False skips the claims (another study's claims read this study's sweeps)."""
    path = resolve_study(name_or_path)
    raw = load_yaml(path)
    for key in raw:
        if key not in STUDY_KEYS:
            raise ConfigError(f"unknown key; known: {', '.join(STUDY_KEYS)}", path=path, field=str(key))
    title = raw.get("title")
    if not isinstance(title, str) or not title:
        raise ConfigError("expected a non-empty string", path=path, field="title")
    desc = raw.get("description", "") or ""
    if not isinstance(desc, str):
        raise ConfigError("expected a string", path=path, field="description")
    sw = raw.get("sweeps")
    if not isinstance(sw, Mapping) or not sw:
        raise ConfigError("expected a non-empty mapping of sweep names to sweep specs", path=path, field="sweeps")
    sweeps: list[tuple[str, SweepSpec]] = []
    for name, data in sw.items():
        name = str(name)
        if not _NAME.match(name):
            raise ConfigError("a sweep name is letters, digits, '_' and '-'", path=path, field=f"sweeps.{name}")
        if not isinstance(data, Mapping):
            raise ConfigError("expected a sweep spec (a mapping)", path=path, field=f"sweeps.{name}")
        try:
            spec = load_sweep_spec(path, data=scale_episodes(data, episodes_scale))
        except ConfigError as exc:
            raise ConfigError(exc.message, path=path,
                              field=f"sweeps.{name}" + (f".{exc.field}" if exc.field else "")) from exc
        sweeps.append((name, spec))
    paired = raw.get("paired")
    if paired is not None:
        if not isinstance(paired, str) or not any(paired in s.keys for _, s in sweeps):
            raise ConfigError(f"expected a grid key of a sweep, got {paired!r}", path=path, field="paired")
    paper = raw.get("paper") or {}
    if not isinstance(paper, Mapping):
        raise ConfigError("expected a mapping", path=path, field="paper")
    for key in paper:
        if key not in PAPER_KEYS:
            raise ConfigError(f"unknown key; known: {', '.join(PAPER_KEYS)}", path=path, field=f"paper.{key}")
    for key in ("note", "source"):
        if not isinstance(paper.get(key, ""), str):
            raise ConfigError("expected a string", path=path, field=f"paper.{key}")
    pcells = _paper_cells(paper.get("cells") or [], dict(sweeps), path)
    claims = parse_claims(paper.get("claims") or [], dict(sweeps), paired, path, _sweeps_of) if with_claims else []
    return Study(name=path.stem, path=path, title=title, description=desc.strip(), sweeps=tuple(sweeps),
                 paired=paired, paper_note=str(paper.get("note", "")).strip(),
                 paper_source=str(paper.get("source", "")), paper_cells=tuple(pcells), claims=tuple(claims))


def _sweeps_of(name: str) -> dict[str, SweepSpec]:
    """A shipped study's sweeps, for a claim that reads another study's cells."""
    if name not in study_names():
        raise ConfigError(f"no study '{name}'; known: {', '.join(study_names())}")
    return dict(load_study(name, with_claims=False).sweeps)


def _paper_cells(raw: Any, sweeps: Mapping[str, SweepSpec], path: Path) -> list[PaperCell]:
    if not isinstance(raw, list):
        raise ConfigError("expected a list", path=path, field="paper.cells")
    out = []
    for i, c in enumerate(raw):
        field = f"paper.cells[{i}]"
        if not isinstance(c, Mapping) or set(c) - {"sweep", "values", "success", "text"}:
            raise ConfigError("expected a mapping of sweep, values, success and/or text", path=path, field=field)
        sweep = c.get("sweep", next(iter(sweeps)) if len(sweeps) == 1 else None)
        if sweep not in sweeps:
            raise ConfigError(f"no sweep '{sweep}'; known: {', '.join(sweeps)}", path=path, field=f"{field}.sweep")
        values = c.get("values") or {}
        names = {cl.name for cl in cells(sweeps[sweep])}
        if not isinstance(values, Mapping) or cell_name(_ordered(values, sweeps[sweep])) not in names:
            raise ConfigError(f"values {values!r} are not a cell of sweep '{sweep}'", path=path,
                              field=f"{field}.values")
        success = c.get("success")
        if success is not None and (isinstance(success, bool) or not isinstance(success, (int, float))
                                    or not 0 <= success <= 100):
            raise ConfigError(f"expected a success rate in [0, 100] %, got {success!r}", path=path,
                              field=f"{field}.success")
        text = c.get("text", "")
        if not isinstance(text, str) or (success is None and not text):
            raise ConfigError("needs a success number or a text", path=path, field=field)
        out.append(PaperCell(sweep=str(sweep), values=dict(values),
                             success=None if success is None else float(success), text=text))
    return out


def _ordered(values: Mapping[str, Any], spec: SweepSpec) -> dict[str, Any]:
    """``values`` in the sweep's grid order (a paper cell may list them in any order)."""
    return {k: values[k] for k in spec.keys if k in values} if set(values) == set(spec.keys) else dict(values)


# --- running and the JSON ------------------------------------------------------------------------

def _cell_json(o: Any) -> dict[str, Any]:
    s = o.summary
    st = cell_stats(s)
    m = s["metrics"]
    return {"name": o.cell.name, "values": dict(o.cell.values), "file": str(o.path), **st,
            "failures": s.get("failures", {}), "alpha_max_deg": m["alpha_max_deg"], "v_max": m["v_max"],
            "omega_max": m["omega_max"], "success_vector": [bool(e["success"]) for e in s["episodes"]],
            "goals": [e["goal"] for e in s["episodes"]], "seed": s["seed"], "start": s["start"],
            "controller": s["controller"], "object": s["object"], "model": s["model"]}


def comparisons(study: Study, sweeps: Mapping[str, Sequence[Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Paired comparisons: cells differing only in the ``paired`` key, its first value against each
    other, when both ran the same goals (exact McNemar)."""
    from cvmpc_ros.evaluation.stats import mcnemar_exact

    if study.paired is None:
        return []
    out = []
    for sname, spec in study.sweeps:
        key = study.paired
        if key not in spec.keys:
            continue
        ref = dict(spec.grid)[key][0]
        cs = sweeps[sname]
        for a in cs:
            if a["values"][key] != ref:
                continue
            rest = {k: v for k, v in a["values"].items() if k != key}
            for b in cs:
                if b is a or {k: v for k, v in b["values"].items() if k != key} != rest:
                    continue
                entry: dict[str, Any] = {"sweep": sname, "key": key, "a": a["name"], "b": b["name"],
                                         "a_value": ref, "b_value": b["values"][key], "others": rest}
                if a["goals"] != b["goals"]:
                    entry["skipped"] = "the cells ran different goals"
                else:
                    entry.update(mcnemar_exact(a["success_vector"], b["success_vector"]).to_json())
                out.append(entry)
    return out


def study_command(name: str, episodes_scale: float) -> str:
    return f"cvmpc study {name}" + ("" if episodes_scale == 1.0 else f" --episodes-scale {episodes_scale:g}")


def provenance() -> dict[str, Any]:
    """What code ran a study: the git commit of the package's checkout (``''`` outside one), whether
    tracked files differed from it, and the UTC date."""
    import datetime
    import subprocess

    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                                  check=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD")
    return {"commit": commit, "dirty": bool(commit) and bool(git("status", "--porcelain", "--untracked-files=no")),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")}


def _took(prov: Mapping[str, Any]) -> str:
    """', in 12 min (3 of 9 cells resumed)': a study's wall time as its JSON recorded it ('' where it did
    not: run before studies recorded it). Resumed cells and cached models make a run shorter than a
    fresh one."""
    if "wall_s" not in prov:
        return ""
    resumed = int(prov.get("cells_resumed", 0))
    cells = resumed + int(prov.get("cells_run", 0))
    return (f", in {float(prov['wall_s']) / 60.0:.0f} min"
            + (f" ({resumed} of {cells} cells resumed from an earlier run)" if resumed else ""))


def run_study(study: Study, *, docs: str | Path = "docs", work: str | Path = "out/study", workers: int = 1,
              use_ray: bool = False, ray_address: str | None = None, episodes_scale: float = 1.0,
              on_episode: Callable[[Any, int, EpisodeResult], None] | None = None,
              on_cell: Callable[[Any, int, int], None] | None = None,
              log: Callable[[str], None] = print) -> Path:
    """Run every sweep of ``study`` (cells in ``work/NAME[-xF]/SWEEP/``, demonstrations and models
    shared by all studies in ``work/_cache/``), write ``docs/study/NAME.json`` and its figures,
    and regenerate ``docs/study.md``. Returns the JSON's path."""
    import time

    from cvmpc_ros.evaluation.sweep_plot import plot_sweep

    ran = provenance()  # at the start: the code that runs the cells (those resumed from WORK may be older)
    t_start = time.monotonic()
    n_ran = n_resumed = 0
    docs = Path(docs)
    tag = study.name if episodes_scale == 1.0 else f"{study.name}-x{episodes_scale:g}"
    work = Path(work)
    results: dict[str, list[dict[str, Any]]] = {}
    figures: dict[str, str] = {}
    for sname, spec in study.sweeps:
        log(f"study {study.name}: sweep {sname} ({len(cells(spec))} cells)")
        res = run_sweep(spec, work / tag / sname, workers=workers, use_ray=use_ray, ray_address=ray_address,
                        cache=work / "_cache", on_episode=on_episode, on_cell=on_cell, log=log)
        results[sname] = [_cell_json(o) for o in res.outcomes]
        n_ran += len(res.ran)
        n_resumed += len(res.outcomes) - len(res.ran)
        for line in summary_table(res):
            log(line)
        fig = docs / "study" / (f"{study.name}.png" if len(study.sweeps) == 1 else f"{study.name}-{sname}.png")
        plot_sweep(spec.keys, [(o.cell.values, cell_stats(o.summary), o.cell.name) for o in res.outcomes], fig,
                   f"{study.title} ({sname})" if len(study.sweeps) > 1 else study.title)
        figures[sname] = fig.name
    data = {
        "name": study.name, "title": study.title, "description": study.description,
        "spec": _rel(study.path), "command": study_command(_study_arg(study), episodes_scale),
        "episodes_scale": episodes_scale, "paired": study.paired,
        "paper": {"note": study.paper_note, "source": study.paper_source,
                  "cells": [{"sweep": c.sweep, "name": cell_name(_ordered(c.values, dict(study.sweeps)[c.sweep])),
                             "success": c.success, "text": c.text} for c in study.paper_cells]},
        "sweeps": {s: {"keys": list(spec.keys), "figure": figures[s], "cells": results[s]}
                   for s, spec in study.sweeps},
        "comparisons": comparisons(study, results),
        "provenance": {**ran, "wall_s": round(time.monotonic() - t_start, 1), "cells_run": n_ran,
                       "cells_resumed": n_resumed},
    }
    path = docs / "study" / f"{study.name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, data)
    log(f"wrote {path}")
    log(f"wrote {write_report(docs)}")
    return path


def _study_arg(study: Study) -> str:
    """How ``cvmpc study`` names ``study``: its name when shipped, else its path."""
    try:
        if study.path.resolve() == (studies_dir() / f"{study.name}.yaml").resolve():
            return study.name
    except OSError:
        pass
    return _rel(study.path)


def _rel(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


# --- the report ----------------------------------------------------------------------------------

def _pct(x: float) -> str:
    return "–" if x != x else f"{100 * x:.1f}"


def _num(m: Mapping[str, float], digits: int = 2) -> str:
    mean, sem = m.get("mean", math.nan), m.get("sem", math.nan)
    return "–" if mean != mean else f"{mean:.{digits}f} ± {sem:.{digits}f}"




def _md(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def _paper_of(claim: Claim, study: Study) -> str:
    """The claim's ``paper`` words, else the paper's numbers of the single cells its check reads."""
    if claim.paper:
        return claim.paper
    specs = dict(study.sweeps)
    by_name = {(c.sweep, cell_name(_ordered(c.values, specs[c.sweep]))): c for c in study.paper_cells}
    out: list[str] = []
    for r in claim.check.refs:
        for sweep, values in r.expected if r.study is None else ():
            p = by_name.get((sweep, cell_name(dict(values))))
            if p is not None:
                label = ", ".join(f"{k}={value_label(v)}" for k, v in values if len(r.values.get(k, ())) != 1) \
                    or r.label()
                num = f"{p.success:.1f} %" if p.success is not None else ""
                text = f"{label}: " + " ".join(x for x in (num, p.text) if x)
                if text not in out:
                    out.append(text)
    return "; ".join(out) or "–"


def claims_table(study: Study, results: Mapping[str, Mapping[str, Any]]) -> tuple[list[str], dict[str, int]]:
    """The "Claims" table of ``study`` on the study JSONs ``results`` (name -> JSON), and the count
    of each verdict."""
    counts = {REPRODUCED: 0, NOT_REPRODUCED: 0, NOT_RUN: 0}
    if not study.claims:
        return ["No claims are listed for this study (`paper.claims` of its YAML).", ""], counts
    lines = ["| claim | check | paper | ours | verdict |", "|---|---|---|---|---|"]
    for c in study.claims:
        v = evaluate(c, study.name, results, study.paired)
        counts[v.status] += 1
        verdict = f"**{v.status}**" if v.status == NOT_REPRODUCED else v.status
        lines.append(f"| {_md(c.text)} | {_md(describe(c.check))} | {_md(_paper_of(c, study))} "
                     f"| {_md(v.ours)} | {verdict} |")
    return [*lines, ""], counts


CLAIMS_NOTE = ("Each claim is checked on our cells as its check column says: success rates as point estimates "
               "(95 % Wilson interval in brackets, successes/episodes in parentheses), metrics as mean ± "
               "standard error over the successful episodes; a filter that matches several cells pools their "
               "episodes; `paired p` is the exact McNemar test on the same goals. `not run`: a cell the check "
               "needs has no result yet.")


def study_markdown(d: Mapping[str, Any], claims: Sequence[str] = ()) -> list[str]:
    """The section of one study JSON; ``claims``: its "Claims" table (:func:`claims_table`)."""
    lines = [f'<a id="{d["name"]}"></a>', "", f"## {d['title']}", ""]
    if d.get("description"):
        lines += [d["description"], ""]
    paper = d.get("paper", {})
    if paper.get("note"):
        src = f" ({paper['source']})" if paper.get("source") else ""
        lines += [f"**Paper{src}:** {paper['note']}", ""]
    prov = d.get("provenance")
    ran = (f" Run on commit `{prov['commit'][:10]}`{' (with uncommitted changes)' if prov.get('dirty') else ''}, "
           f"{prov['date']}{_took(prov)}." if prov and prov.get("commit") else
           f" Run on {prov['date']}, outside a git checkout." if prov else
           " Run before studies recorded their commit (session 8 or earlier).")
    lines += [f"Made by `{d['command']}` from `{d['spec']}`"
              + ("" if d.get("episodes_scale", 1.0) == 1.0 else
                 f" — **episodes scaled by {d['episodes_scale']:g}: not the paper's counts**") + "." + ran, ""]
    if claims:
        lines += ["### Claims", "", *claims]
        if len(d["sweeps"]) == 1:
            lines += ["### Cells", ""]
    by_name = {(c["sweep"], c["name"]): c for c in paper.get("cells", [])}
    for sname, sw in d["sweeps"].items():
        keys = sw["keys"]
        if len(d["sweeps"]) > 1:
            lines += [f"### {sname}", ""]
        has_paper = any(s == sname for s, _ in by_name)
        head = [*(f"`{k}`" for k in keys), "episodes", "success % [95 % CI]", "median time [s]",
                "α_max [deg]", "‖v‖_max [m/s]", "failures", *(["paper success %"] if has_paper else [])]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for c in sw["cells"]:
            lo, hi = c["ci95"]
            fails = ", ".join(f"{k} {v}" for k, v in sorted(c.get("failures", {}).items())) or "–"
            t = c["time_median_s"]
            row = [*(value_label(c["values"][k]) for k in keys), str(c["n"]),
                   f"{_pct(c['rate'])} [{_pct(lo)}, {_pct(hi)}]", "–" if t != t else f"{t:.2f}",
                   _num(c["alpha_max_deg"], 1), _num(c["v_max"]), fails]
            if has_paper:
                p = by_name.get((sname, c["name"]))
                parts = [] if p is None else [f"{p['success']:.1f}" if p["success"] is not None else "", p["text"]]
                row.append(" ".join(x for x in parts if x))
            lines.append("| " + " | ".join(row) + " |")
        lines += ["", f"![{d['name']} {sname}](study/{sw['figure']})", ""]
    comps = d.get("comparisons", [])
    if comps:
        lines += [f"Paired on the same goals (exact McNemar, two-sided), `{d['paired']}`:", "",
                  "| sweep | other keys | A | B | A % | B % | A only : B only | p |", "|" + "---|" * 8]
        for c in comps:
            others = ", ".join(f"{k}={value_label(v)}" for k, v in c["others"].items()) or "–"
            if "skipped" in c:
                lines.append(f"| {c['sweep']} | {others} | {value_label(c['a_value'])} | {value_label(c['b_value'])} "
                             f"| | | {c['skipped']} | |")
                continue
            n = c["n"]
            lines.append(f"| {c['sweep']} | {others} | {value_label(c['a_value'])} | {value_label(c['b_value'])} "
                         f"| {100 * c['successes_a'] / n:.1f} | {100 * c['successes_b'] / n:.1f} "
                         f"| {c['only_a']} : {c['only_b']} | {c['p_value']:.3g} |")
        lines.append("")
    return lines


def _spec_of(d: Mapping[str, Any]) -> Study | None:
    """The study YAML a JSON was made from (its ``spec``, else the shipped one of its name), None when gone."""
    spec = Path(str(d.get("spec", "")))
    if spec.suffix in (".yaml", ".yml") and spec.is_file():
        return load_study(spec)
    if d["name"] in study_names():
        return load_study(d["name"])
    return None


def write_report(docs: str | Path = "docs") -> Path:
    """Regenerate ``docs/study.md`` from every ``docs/study/*.json``, the claims of each study
    (``paper.claims`` of its YAML) checked on them."""
    docs = Path(docs)
    results: dict[str, dict[str, Any]] = {}
    for f in sorted((docs / "study").glob("*.json")):
        try:
            d = json.loads(f.read_text())
            results[str(d["name"])] = d
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{f}: not a study JSON of cvmpc study ({exc})") from exc
    body: list[str] = []
    summary: list[tuple[str, str, dict[str, int] | None, str]] = []  # anchor, title, counts, note
    for name, d in results.items():
        st = _spec_of(d)
        try:
            table, counts = claims_table(st, results) if st is not None else (
                ["The study's YAML is gone: no claims to check.", ""], None)
            body += study_markdown(d, table)
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{docs / 'study' / name}.json: not a study JSON of cvmpc study ({exc})") from exc
        scale = d.get("episodes_scale", 1.0)
        summary.append((name, d["title"], counts, "" if scale == 1.0 else f"episodes scaled by {scale:g}"))
    pending = [load_study(n) for n in study_names() if n not in results]
    if pending:
        body += ["## Not run yet", "",
                 "| study | paper | cells | episodes | command |", "|---|---|---|---|---|"]
        for st in pending:
            cs = [c for _, spec in st.sweeps for c in cells(spec)]
            body.append(f"| {st.title} | {st.paper_source or '–'} | {len(cs)} | "
                        f"{sum(int(c.eval.get('episodes', 60)) for c in cs)} | `{study_command(st.name, 1.0)}` |")
        body.append("")
        for st in pending:
            table, counts = claims_table(st, results)
            src = f" ({st.paper_source})" if st.paper_source else ""
            body += [f'<a id="{st.name}"></a>', "", f"### {st.title}", "",
                     f"**Paper{src}:** {st.paper_note}", "", f"Not run yet: `{study_command(st.name, 1.0)}`.", "",
                     *table]
            summary.append((st.name, st.title, counts, "not run yet"))
    lines = ["# The paper's experiments, re-run", "",
             "Generated by `cvmpc study --report` from `docs/study/*.json` (each study by the command shown "
             "in its section; `cvmpc study all` runs them all) and the claims of `config/studies/*.yaml` "
             "(`paper.claims`). Success rates with 95 % Wilson intervals; "
             "α_max, ‖v‖_max as mean ± standard error over the successful episodes; the paper's numbers "
             "from its LaTeX source. Do not edit by hand.", "",
             "## The paper's claims: reproduced or not", "", CLAIMS_NOTE, "",
             "| study | reproduced | not reproduced | not run | note |", "|---|---|---|---|---|"]
    for anchor, title, counts, note in summary:
        if counts is None:
            lines.append(f"| [{title}](#{anchor}) | | | | no claims: the YAML is gone |")
            continue
        lines.append(f"| [{title}](#{anchor}) | {counts[REPRODUCED]} | {counts[NOT_REPRODUCED]} "
                     f"| {counts[NOT_RUN]} | {note} |")
    total = {k: sum(c[k] for _, _, c, _ in summary if c is not None) for k in (REPRODUCED, NOT_REPRODUCED, NOT_RUN)}
    lines += [f"| all | {total[REPRODUCED]} | {total[NOT_REPRODUCED]} | {total[NOT_RUN]} | |", "", *body]
    out = docs / "study.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(".study.md.tmp")
    tmp.write_text("\n".join(lines).rstrip() + "\n")
    tmp.replace(out)
    return out
