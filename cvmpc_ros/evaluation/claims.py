"""The paper's claims as checks over a study's cells (``paper.claims`` of ``config/studies/*.yaml``).

A claim is one sentence of the paper's claim and a check over our results::

    claims:
      - text: "ISP succeeds in (about) 100 % of the episodes"
        paper: "100 %"            # optional: what the paper reports (else its numbers of the cells used)
        check: {kind: at_least, cell: {controller: cvmpc}, success: 95}

**Cells.** A check names cells by a *filter*: a mapping of grid keys to a value or a list of
values; a key left out matches every value, ``{}`` every cell. ``sweep:`` (a name or a list)
limits it to those sweeps (default: every sweep of the study; a filter's keys must be grid keys
of each), ``study:`` reads another study's cells. The cells a filter matches are *pooled*: their
episodes counted together, so ``{object: brick}`` in a study with a centre and a left sweep is
the 80 episodes of both. A check on a metric needs filters of one cell each.

**Kinds** (success in %, a metric in its unit; ``metric`` one of :data:`METRICS`, default
``success``):

- ``at_least`` / ``below``: ``cell`` (pooled) or ``each`` (every distinct cell of the filter, a cell
  pooled over the sweeps), ``success``: the success rate is >= / < the number.
- ``greater``: ``a``, ``b``: A's metric exceeds B's by more than ``by`` (default 0);
  ``significant: true`` (success only, in a ``paired`` study, A and B differing only in the paired
  key) also needs the exact McNemar p < 0.05 of their paired episodes.
- ``within``: ``a``, ``b``, ``by``: A's and B's metric differ by at most ``by``.
- ``order``: ``cells`` (two or more filters): their metric strictly falls in the order given.
- ``best_at``: ``at`` and optionally ``among`` (default every cell): among the cells of ``among``
  (each pooled over the sweeps), the highest success rate is reached by one of ``at`` (ties count).

A claim whose cells are not all in the results is ``not run``; otherwise ``reproduced`` or
``not reproduced``, with the numbers the check used. Rates are point estimates; their 95 %
Wilson intervals are shown beside them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.evaluation.stats import mcnemar_exact, wilson_interval
from cvmpc_ros.evaluation.sweep import SweepSpec, value_label

#: a metric's name -> (its words, its unit); ``success`` is the rate, the others are the cell's
#: mean over its successful episodes (``time_median_s``: their median)
METRICS: dict[str, tuple[str, str]] = {
    "success": ("success", "%"),
    "alpha_max_deg": ("α_max", "deg"),
    "v_max": ("‖v‖_max", "m/s"),
    "omega_max": ("‖ω‖_max", "rad/s"),
    "time_median_s": ("median time", "s"),
}
#: a kind -> (its required keys, its optional keys)
KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "at_least": (("success",), ("cell", "each")),
    "below": (("success",), ("cell", "each")),
    "greater": (("a", "b"), ("metric", "by", "significant")),
    "within": (("a", "b", "by"), ("metric",)),
    "order": (("cells",), ("metric",)),
    "best_at": (("at",), ("among",)),
}
CLAIM_KEYS = ("text", "paper", "check")
REPRODUCED, NOT_REPRODUCED, NOT_RUN = "reproduced", "not reproduced", "not run"
ALPHA = 0.05  #: the significance level of ``significant: true``


@dataclass(frozen=True)
class Ref:
    """A filter over the cells of one study (module docstring)."""

    study: str | None  #: None: the claim's own study
    sweeps: tuple[str, ...]  #: the sweeps it reads
    values: Mapping[str, tuple[Any, ...]]  #: grid key -> the values it matches
    expected: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]  #: (sweep, values) of the cells it matches

    def matches(self, values: Mapping[str, Any]) -> bool:
        return all(k in values and values[k] in vs for k, vs in self.values.items())

    def label(self) -> str:
        parts = [f"{k}={value_label(vs[0])}" if len(vs) == 1 else f"{k} ∈ {{{', '.join(value_label(v) for v in vs)}}}"
                 for k, vs in self.values.items()]
        text = ", ".join(parts) or f"all {len(self.expected)} cells"
        return f"{self.study}: {text}" if self.study else text


@dataclass(frozen=True)
class Check:
    kind: str
    refs: tuple[Ref, ...]  #: cell/each: one; greater/within: a, b; order: the cells; best_at: among, at
    each: bool = False
    value: float = 0.0  #: at_least/below: the success [%]; greater/within: ``by``
    metric: str = "success"
    significant: bool = False


@dataclass(frozen=True)
class Claim:
    text: str
    paper: str  #: what the paper reports, "" when not given
    check: Check


@dataclass(frozen=True)
class Verdict:
    status: str  #: REPRODUCED, NOT_REPRODUCED or NOT_RUN
    ours: str  #: the numbers the check used


# --- parsing -------------------------------------------------------------------------------------

SweepsOf = Callable[[str], Mapping[str, SweepSpec]]


def parse_claims(raw: Any, sweeps: Mapping[str, SweepSpec], paired: str | None, path: Path,
                 sweeps_of: SweepsOf, field: str = "paper.claims") -> list[Claim]:
    """Validate ``paper.claims``; a ConfigError names ``path`` and the field. ``sweeps_of(name)``
    gives another study's sweeps (raising ConfigError when there is none)."""
    if not isinstance(raw, list):
        raise ConfigError("expected a list of claims", path=path, field=field)
    return [_claim(c, sweeps, paired, path, sweeps_of, f"{field}[{i}]") for i, c in enumerate(raw)]


def _claim(raw: Any, sweeps: Mapping[str, SweepSpec], paired: str | None, path: Path, sweeps_of: SweepsOf,
           field: str) -> Claim:
    if not isinstance(raw, Mapping):
        raise ConfigError("expected a mapping of text, check and optionally paper", path=path, field=field)
    for key in raw:
        if key not in CLAIM_KEYS:
            raise ConfigError(f"unknown key; known: {', '.join(CLAIM_KEYS)}", path=path, field=f"{field}.{key}")
    for key in ("text", "paper"):
        v = raw.get(key, "")
        if not isinstance(v, str) or (key == "text" and not v.strip()):
            raise ConfigError("expected a non-empty string" if key == "text" else "expected a string", path=path,
                              field=f"{field}.{key}")
    if "check" not in raw:
        raise ConfigError("a claim needs a check", path=path, field=f"{field}.check")
    check = _check(raw["check"], sweeps, paired, path, sweeps_of, f"{field}.check")
    return Claim(text=" ".join(str(raw["text"]).split()), paper=str(raw.get("paper", "")), check=check)


def _check(raw: Any, sweeps: Mapping[str, SweepSpec], paired: str | None, path: Path, sweeps_of: SweepsOf,
           field: str) -> Check:
    if not isinstance(raw, Mapping) or "kind" not in raw:
        raise ConfigError(f"expected a mapping with a kind ({', '.join(KINDS)})", path=path, field=field)
    kind = raw["kind"]
    if kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}", path=path, field=f"{field}.kind")
    required, optional = KINDS[kind]
    for key in raw:
        if key != "kind" and key not in required + optional:
            raise ConfigError(f"unknown key for kind {kind}; known: {', '.join(required + optional)}", path=path,
                              field=f"{field}.{key}")
    for key in required:
        if key not in raw:
            raise ConfigError(f"kind {kind} needs '{key}'", path=path, field=f"{field}.{key}")

    def ref(key: str, raw_ref: Any = None, f: str | None = None) -> Ref:
        return _ref(raw[key] if raw_ref is None else raw_ref, sweeps, path, sweeps_of, f or f"{field}.{key}")

    metric = raw.get("metric", "success")
    if metric not in METRICS:
        raise ConfigError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}", path=path,
                          field=f"{field}.metric")

    if kind in ("at_least", "below"):
        if ("cell" in raw) == ("each" in raw):
            raise ConfigError(f"kind {kind} needs one of 'cell' (pooled) and 'each'", path=path, field=field)
        key = "cell" if "cell" in raw else "each"
        return Check(kind=kind, refs=(ref(key),), each=key == "each",
                     value=_number(raw["success"], path, f"{field}.success", 0.0, 100.0))
    if kind in ("greater", "within"):
        a, b = ref("a"), ref("b")
        by = _number(raw.get("by", 0.0), path, f"{field}.by", 0.0, 100.0 if metric == "success" else math.inf)
        if kind == "within" and by == 0:
            raise ConfigError("expected a tolerance > 0", path=path, field=f"{field}.by")
        significant = raw.get("significant", False)
        if not isinstance(significant, bool):
            raise ConfigError("expected true or false", path=path, field=f"{field}.significant")
        if significant:
            _check_paired(a, b, metric, paired, path, f"{field}.significant")
        refs: tuple[Ref, ...] = (a, b)
    elif kind == "order":
        cs = raw["cells"]
        if not isinstance(cs, list) or len(cs) < 2:
            raise ConfigError("expected a list of two or more cell filters", path=path, field=f"{field}.cells")
        refs = tuple(ref("cells", c, f"{field}.cells[{i}]") for i, c in enumerate(cs))
        significant, by = False, 0.0
    else:  # best_at
        among = ref("among", raw.get("among", {}))
        at = ref("at")
        if at.study != among.study or not set(at.expected) & set(among.expected):
            raise ConfigError("'at' matches none of the cells of 'among'", path=path, field=f"{field}.at")
        refs, significant, by = (among, at), False, 0.0
    if metric != "success":
        for r, name in zip(refs, ("a", "b") if kind != "order" else [f"cells[{i}]" for i in range(len(refs))],
                           strict=True):
            if len(r.expected) != 1:
                raise ConfigError(f"a check of {metric} needs a filter of one cell, this one matches "
                                  f"{len(r.expected)}", path=path, field=f"{field}.{name}")
    return Check(kind=kind, refs=refs, value=by, metric=metric, significant=significant)


def _number(v: Any, path: Path, field: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
        raise ConfigError(f"expected a number in [{lo:g}, {hi:g}], got {v!r}", path=path, field=field)
    return float(v)


def _ref(raw: Any, sweeps: Mapping[str, SweepSpec], path: Path, sweeps_of: SweepsOf, field: str) -> Ref:
    if not isinstance(raw, Mapping):
        raise ConfigError("expected a cell filter: a mapping of grid keys to a value or a list of values",
                          path=path, field=field)
    study = raw.get("study")
    if study is not None:
        if not isinstance(study, str):
            raise ConfigError("expected a study name", path=path, field=f"{field}.study")
        try:
            sweeps = sweeps_of(study)
        except ConfigError as exc:
            raise ConfigError(exc.message, path=path, field=f"{field}.study") from exc
    names = raw.get("sweep", list(sweeps))
    names = [names] if isinstance(names, str) else names
    if not isinstance(names, list) or not names or any(s not in sweeps for s in names):
        raise ConfigError(f"expected a sweep or a list of sweeps of {', '.join(sweeps)}, got {raw.get('sweep')!r}",
                          path=path, field=f"{field}.sweep")
    values: dict[str, tuple[Any, ...]] = {}
    for key, v in raw.items():
        if key in ("study", "sweep"):
            continue
        vs = tuple(v) if isinstance(v, list) else (v,)
        for s in names:
            grid = dict(sweeps[s].grid)
            if key not in grid:
                raise ConfigError(f"not a grid key of sweep '{s}'; its keys: {', '.join(grid) or 'none'}", path=path,
                                  field=f"{field}.{key}")
            bad = [x for x in vs if x not in grid[key]]
            if bad or not vs:
                raise ConfigError(f"{bad[0] if bad else v!r} is not a value of '{key}' in sweep '{s}'; its values: "
                                  f"{', '.join(map(str, grid[key]))}", path=path, field=f"{field}.{key}")
        values[str(key)] = vs
    r = Ref(study=study, sweeps=tuple(names), values=values, expected=())
    expected = tuple((s, tuple(zip(sweeps[s].keys, combo, strict=True))) for s in names
                     for combo in _combos(sweeps[s]) if r.matches(dict(zip(sweeps[s].keys, combo, strict=True))))
    return Ref(study=study, sweeps=tuple(names), values=values, expected=expected)


def _combos(spec: SweepSpec) -> list[tuple[Any, ...]]:
    return list(itertools.product(*(vals for _, vals in spec.grid)))


def _check_paired(a: Ref, b: Ref, metric: str, paired: str | None, path: Path, field: str) -> None:
    """``significant: true`` needs A's and B's cells to pair off one to one, differing in ``paired`` only."""
    if metric != "success":
        raise ConfigError("a paired test is of the success only", path=path, field=field)
    if paired is None or a.study is not None or b.study is not None:
        raise ConfigError("a paired test needs a 'paired' study and cells of this study", path=path, field=field)
    if _pairs(a.expected, b.expected, paired) is None:
        raise ConfigError(f"the cells of 'a' and 'b' must pair off one to one, differing only in '{paired}'",
                          path=path, field=field)


def _pairs(a: Sequence[Any], b: Sequence[Any], key: str) -> list[tuple[Any, Any]] | None:
    """(sweep, values) of A and B paired: same sweep, same values but ``key``'s, which differs."""
    def rest(c: Any) -> tuple[Any, ...]:
        s, vals = c
        return (s, tuple((k, v) for k, v in _items(vals) if k != key))

    by_rest = {rest(c): c for c in b}
    out = []
    for c in a:
        d = by_rest.pop(rest(c), None)
        if d is None or dict(_items(c[1])).get(key) == dict(_items(d[1])).get(key):
            return None
        out.append((c, d))
    return out if not by_rest and len(out) == len(a) == len(b) else None


def _items(vals: Any) -> list[tuple[str, Any]]:
    return list(vals.items()) if isinstance(vals, Mapping) else list(vals)


# --- evaluation ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Group:
    label: str
    cells: tuple[Mapping[str, Any], ...]

    @property
    def n(self) -> int:
        return sum(int(c["n"]) for c in self.cells)

    @property
    def successes(self) -> int:
        return sum(int(c["successes"]) for c in self.cells)

    def rate(self) -> float:
        """[%]"""
        return 100.0 * self.successes / self.n if self.n else math.nan

    def metric(self, name: str) -> float:
        if name == "success":
            return self.rate()
        (c,) = self.cells
        m = c[name]
        return float(m["mean"] if isinstance(m, Mapping) else m)

    def text(self, name: str, label: bool = True) -> str:
        head = f"{self.label}: " if self.label and label else ""
        if name == "success":
            lo, hi = wilson_interval(self.successes, self.n)
            return f"{head}{self.rate():.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({self.successes}/{self.n})"
        (c,) = self.cells
        m, unit = c[name], METRICS[name][1]
        if isinstance(m, Mapping):
            return f"{head}{m['mean']:.2f} ± {m['sem']:.2f} {unit}"
        return f"{head}{float(m):.2f} {unit}"


class _Missing(Exception):
    pass


def _cells_of(ref: Ref, study: str, results: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, Mapping[str, Any]]]:
    """(sweep, cell JSON) of every cell ``ref`` matches; _Missing when one has not run."""
    d = results.get(ref.study or study)
    if d is None:
        raise _Missing
    out = []
    for s in ref.sweeps:
        out += [(s, c) for c in d.get("sweeps", {}).get(s, {}).get("cells", []) if ref.matches(c["values"])]
    got = {(s, tuple(sorted(c["values"].items()))) for s, c in out}
    want = {(s, tuple(sorted(v))) for s, v in ref.expected}
    if not want <= got:
        raise _Missing
    return [(s, c) for s, c in out if (s, tuple(sorted(c["values"].items()))) in want]


def _groups(ref: Ref, study: str, results: Mapping[str, Mapping[str, Any]], each: bool) -> list[_Group]:
    """The cells of ``ref``: one pooled group, or (``each``) one per distinct values, pooled over sweeps."""
    cs = _cells_of(ref, study, results)
    if not each:
        return [_Group(ref.label(), tuple(c for _, c in cs))]
    varying = [k for k in (cs[0][1]["values"] if cs else {}) if len({_key(c["values"][k]) for _, c in cs}) > 1]
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for _, c in cs:
        groups.setdefault(tuple(sorted((k, _key(v)) for k, v in c["values"].items())), []).append(c)
    return [_Group(", ".join(f"{k}={value_label(g[0]['values'][k])}" for k in varying) or ref.label(), tuple(g))
            for g in groups.values()]


def _key(v: Any) -> Any:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v


def evaluate(claim: Claim, study: str, results: Mapping[str, Mapping[str, Any]], paired: str | None = None) -> Verdict:
    """``claim`` of ``study`` on the study JSONs ``results`` (name -> JSON of ``cvmpc study``)."""
    ch = claim.check
    try:
        if ch.kind in ("at_least", "below"):
            groups = _groups(ch.refs[0], study, results, ch.each)
            held = [(g.rate() >= ch.value) if ch.kind == "at_least" else (g.rate() < ch.value) for g in groups]
            return _verdict(all(held), "; ".join(g.text("success", ch.each) for g in groups))
        if ch.kind in ("greater", "within"):
            a, b = (_groups(r, study, results, False)[0] for r in ch.refs)
            diff = a.metric(ch.metric) - b.metric(ch.metric)
            unit = " points" if ch.metric == "success" else f" {METRICS[ch.metric][1]}"
            ours = (f"A {a.text(ch.metric, False)} vs B {b.text(ch.metric, False)}; "
                    f"A − B = {diff:+.{1 if ch.metric == 'success' else 3}f}{unit}")
            if ch.kind == "within":
                return _verdict(abs(diff) <= ch.value, ours)
            ok = diff > ch.value
            if ch.metric == "success" and paired is not None and ch.refs[0].study is None \
                    and ch.refs[1].study is None:
                p = _paired_p(ch.refs[0], ch.refs[1], study, results, paired)
                if p is not None:
                    ours += f"; paired p = {p:.3g}"
                    ok = ok and (not ch.significant or p < ALPHA)
                elif ch.significant:
                    return Verdict(NOT_RUN, ours + "; no paired test: the cells ran different goals")
            return _verdict(ok, ours)
        if ch.kind == "order":
            gs = [_Group(label, _groups(r, study, results, False)[0].cells)
                  for r, label in zip(ch.refs, short_labels(ch.refs), strict=True)]
            xs = [g.metric(ch.metric) for g in gs]
            return _verdict(all(x > y for x, y in itertools.pairwise(xs)), " > ".join(g.text(ch.metric) for g in gs))
        among, at = ch.refs
        groups = _groups(among, study, results, True)
        best = max(g.rate() for g in groups)
        top = [g for g in groups if g.rate() == best]
        at_groups = [g for g in groups if all(at.matches(c["values"]) for c in g.cells)]
        at_best = max(at_groups, key=lambda g: g.rate())
        ties = "" if len(top) == 1 else f" (and {len(top) - 1} more at that rate)"
        ours = f"best {top[0].text('success')}{ties}; at the claim's cells: {at_best.text('success')}"
        return _verdict(at_best.rate() == best, ours)
    except _Missing:
        return Verdict(NOT_RUN, "–")


def _verdict(ok: bool, ours: str) -> Verdict:
    return Verdict(REPRODUCED if ok else NOT_REPRODUCED, ours)


def _paired_p(a: Ref, b: Ref, study: str, results: Mapping[str, Mapping[str, Any]], key: str) -> float | None:
    """The exact McNemar p of A's and B's cells paired off (same goals), None when they do not pair."""
    ca = [(s, c) for s, c in _cells_of(a, study, results)]
    cb = [(s, c) for s, c in _cells_of(b, study, results)]
    by = {(s, tuple(sorted(c["values"].items()))): c for s, c in cb}
    pairs = _pairs([(s, c["values"]) for s, c in ca], [(s, c["values"]) for s, c in cb], key)
    if pairs is None:
        return None
    va: list[bool] = []
    vb: list[bool] = []
    for (s, x), (_, y) in pairs:
        cx = next(c for t, c in ca if t == s and c["values"] == x)
        cy = by[(s, tuple(sorted(y.items())))]
        if cx.get("goals") != cy.get("goals") or len(cx["success_vector"]) != len(cy["success_vector"]):
            return None
        va += cx["success_vector"]
        vb += cy["success_vector"]
    return mcnemar_exact(va, vb).p_value


def short_labels(refs: Sequence[Ref]) -> list[str]:
    """Labels of ``refs`` by the keys whose values differ between them (full labels when none do)."""
    keys = [k for k in dict.fromkeys(k for r in refs for k in r.values) if len({r.values.get(k) for r in refs}) > 1]
    if not keys or any(r.study for r in refs):
        return [r.label() for r in refs]
    return [", ".join(f"{k}={'/'.join(value_label(v) for v in r.values[k])}" if k in r.values else f"any {k}"
                      for k in keys) for r in refs]


# --- words ---------------------------------------------------------------------------------------

def describe(check: Check) -> str:
    """The check in words, for the report."""
    m = METRICS[check.metric][0]
    unit = " points" if check.metric == "success" else f" {METRICS[check.metric][1]}"
    if check.kind in ("at_least", "below"):
        op = "≥" if check.kind == "at_least" else "<"
        r = check.refs[0]
        what = f"each of {r.label()}" if check.each else r.label()
        return f"success of {what} {op} {check.value:g} %"
    if check.kind in ("greater", "within"):
        a, b = check.refs
        if check.kind == "within":
            return f"{m} of A and B within {check.value:g}{unit}; A: {a.label()}, B: {b.label()}"
        by = f" by > {check.value:g}{unit}" if check.value else ""
        sig = f", paired p < {ALPHA:g}" if check.significant else ""
        return f"{m} A > B{by}{sig}; A: {a.label()}, B: {b.label()}"
    if check.kind == "order":
        refs = check.refs
        same = [k for k, v in refs[0].values.items() if all(r.values.get(k) == v for r in refs) and len(v) == 1]
        common = f" (each {', '.join(f'{k}={value_label(refs[0].values[k][0])}' for k in same)})" if same else ""
        return f"{m}{common}: " + " > ".join(short_labels(refs))
    among, at = check.refs
    return f"highest success of {among.label()} at {at.label()}"
