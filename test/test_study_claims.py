"""The paper's claims of a study (``paper.claims``): every kind of check on small synthetic results,
holding and failing; cells not run; bad claims rejected with the file and the field; the report's
verdicts on the shipped pessimism JSON."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from cvmpc_ros.errors import ConfigError
from cvmpc_ros.evaluation.claims import ALPHA, NOT_REPRODUCED, NOT_RUN, REPRODUCED, Verdict, evaluate
from cvmpc_ros.evaluation.stats import mcnemar_exact, wilson_interval
from cvmpc_ros.evaluation.study import load_study, study_names, write_report

ROOT = Path(__file__).resolve().parent.parent
GOAL, ORIENT = "mpc-goal", "mpc-orientation"
SWEEP = {"eval": {"episodes": 20, "time_limit": 0.4}, "grid": {"seed": [0, 1], "controller": [GOAL, ORIENT]}}


def study_yaml(tmp: Path, claims: list[Any], sweeps: dict[str, Any] | None = None,
               paired: str | None = "controller") -> Path:
    data: dict[str, Any] = {"title": "Claims", "sweeps": sweeps or {"main": SWEEP},
                            "paper": {"note": "n", "source": "s", "claims": claims}}
    if paired:
        data["paired"] = paired
    p = tmp / "claims.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def sv(k: int, n: int = 20) -> list[bool]:
    return [True] * k + [False] * (n - k)


def cell(values: dict[str, Any], succ: list[bool], alpha: float = 6.0, v: float = 0.5,
         t: float = 2.0) -> dict[str, Any]:
    n, k = len(succ), sum(succ)
    return {"name": "_".join(f"{a}={b}" for a, b in values.items()), "values": values, "n": n, "successes": k,
            "rate": k / n, "ci95": list(wilson_interval(k, n)), "success_vector": succ,
            "goals": [[0.01 * i, 0.0, 0.3] for i in range(n)], "alpha_max_deg": {"mean": alpha, "sem": 0.1},
            "v_max": {"mean": v, "sem": 0.01}, "omega_max": {"mean": 0.6, "sem": 0.01}, "time_median_s": t}


#: seed 0: mpc-goal 20/20, mpc-orientation 10/20 (10 : 0 discordant, p = 2/1024);
#: seed 1: mpc-goal 18/20, mpc-orientation 19/20 (0 : 1 discordant, p = 1)
MAIN = [cell({"seed": 0, "controller": GOAL}, sv(20)),
        cell({"seed": 0, "controller": ORIENT}, sv(10), alpha=3.0, v=0.3, t=3.0),
        cell({"seed": 1, "controller": GOAL}, sv(18)),
        cell({"seed": 1, "controller": ORIENT}, sv(19))]


def results(cs: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    return {"claims": {"name": "claims", "sweeps": {"main": {"keys": ["seed", "controller"],
                                                             "cells": MAIN if cs is None else cs}}}}


def verdict(tmp: Path, check: dict[str, Any], res: dict[str, Any] | None = None, **kw: Any) -> Verdict:
    st = load_study(study_yaml(tmp, [{"text": "a claim", "check": check}], **kw))
    (claim,) = st.claims
    return evaluate(claim, st.name, results() if res is None else res, st.paired)


def c(seed: int, ctrl: str) -> dict[str, Any]:
    return {"seed": seed, "controller": ctrl}


@pytest.mark.parametrize(("check", "status"), [
    ({"kind": "at_least", "cell": c(0, GOAL), "success": 95}, REPRODUCED),
    ({"kind": "at_least", "cell": c(0, ORIENT), "success": 95}, NOT_REPRODUCED),
    ({"kind": "below", "cell": c(0, ORIENT), "success": 60}, REPRODUCED),
    ({"kind": "below", "cell": c(0, ORIENT), "success": 50}, NOT_REPRODUCED),  # 50 % is not below 50
    ({"kind": "at_least", "each": {"controller": GOAL}, "success": 90}, REPRODUCED),  # 100 and 90
    ({"kind": "at_least", "each": {}, "success": 90}, NOT_REPRODUCED),  # seed 0 orientation: 50
    ({"kind": "at_least", "cell": {"controller": ORIENT}, "success": 70}, REPRODUCED),  # pooled 29/40
    ({"kind": "at_least", "cell": {"controller": ORIENT}, "success": 75}, NOT_REPRODUCED),
    ({"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "significant": True}, REPRODUCED),
    ({"kind": "greater", "a": c(1, ORIENT), "b": c(1, GOAL)}, REPRODUCED),
    ({"kind": "greater", "a": c(1, ORIENT), "b": c(1, GOAL), "significant": True}, NOT_REPRODUCED),  # p = 1
    ({"kind": "greater", "a": c(1, GOAL), "b": c(1, ORIENT)}, NOT_REPRODUCED),
    ({"kind": "greater", "a": {"controller": GOAL}, "b": {"controller": ORIENT}, "significant": True},
     REPRODUCED),  # both seeds paired: 38/40 against 29/40, 10 : 1 discordant
    ({"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "by": 40}, REPRODUCED),
    ({"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "by": 60}, NOT_REPRODUCED),
    ({"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "metric": "alpha_max_deg"}, REPRODUCED),
    ({"kind": "greater", "a": c(0, ORIENT), "b": c(0, GOAL), "metric": "v_max"}, NOT_REPRODUCED),
    ({"kind": "greater", "a": c(0, ORIENT), "b": c(0, GOAL), "metric": "time_median_s"}, REPRODUCED),
    ({"kind": "within", "a": c(1, GOAL), "b": c(1, ORIENT), "by": 10}, REPRODUCED),
    ({"kind": "within", "a": c(0, GOAL), "b": c(0, ORIENT), "by": 10}, NOT_REPRODUCED),
    ({"kind": "within", "a": c(0, GOAL), "b": c(0, ORIENT), "metric": "v_max", "by": 0.25}, REPRODUCED),
    ({"kind": "within", "a": c(0, GOAL), "b": c(0, ORIENT), "metric": "v_max", "by": 0.1}, NOT_REPRODUCED),
    ({"kind": "order", "cells": [c(0, GOAL), c(1, ORIENT), c(1, GOAL), c(0, ORIENT)]}, REPRODUCED),
    ({"kind": "order", "cells": [c(1, GOAL), c(1, ORIENT)]}, NOT_REPRODUCED),
    ({"kind": "best_at", "at": c(0, GOAL)}, REPRODUCED),
    ({"kind": "best_at", "at": {"controller": ORIENT}}, NOT_REPRODUCED),
    ({"kind": "best_at", "among": {"seed": 1}, "at": {"controller": ORIENT}}, REPRODUCED),
    ({"kind": "best_at", "among": {"seed": 1}, "at": {"controller": GOAL}}, NOT_REPRODUCED),
])
def test_each_kind_holds_or_not(tmp_path: Path, check: dict[str, Any], status: str) -> None:
    v = verdict(tmp_path, check)
    assert v.status == status, v.ours
    assert v.ours and v.ours != "–"


def test_ours_shows_the_numbers_the_check_used(tmp_path: Path) -> None:
    v = verdict(tmp_path, {"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "significant": True})
    assert "A 100.0 [83.9, 100.0] (20/20) vs B 50.0 [" in v.ours and "A − B = +50.0 points" in v.ours
    assert "paired p = 0.00195" in v.ours
    v = verdict(tmp_path, {"kind": "at_least", "each": {"controller": ORIENT}, "success": 90})
    assert v.ours.startswith("seed=0: 50.0 [") and "seed=1: 95.0 [" in v.ours
    v = verdict(tmp_path, {"kind": "best_at", "at": {"seed": 1}})
    assert v.status == NOT_REPRODUCED and v.ours.startswith("best seed=0, controller=mpc-goal: 100.0")
    assert "at the claim's cells: seed=1, controller=mpc-orientation: 95.0" in v.ours


def test_best_at_counts_ties(tmp_path: Path) -> None:
    tied = [*MAIN[:2], cell(c(1, GOAL), sv(20)), MAIN[3]]
    v = verdict(tmp_path, {"kind": "best_at", "at": c(1, GOAL)}, results(tied))
    assert v.status == REPRODUCED and "(and 1 more at that rate)" in v.ours


def test_missing_cells_are_not_run(tmp_path: Path) -> None:
    v = verdict(tmp_path, {"kind": "at_least", "each": {}, "success": 10}, results(MAIN[:3]))
    assert v == Verdict(NOT_RUN, "–")
    v = verdict(tmp_path, {"kind": "at_least", "cell": c(0, GOAL), "success": 10}, results(MAIN[:3]))
    assert v.status == REPRODUCED  # the cell it reads is there
    assert verdict(tmp_path, {"kind": "best_at", "at": c(0, GOAL)}, {}).status == NOT_RUN


def test_paired_test_needs_the_same_goals(tmp_path: Path) -> None:
    moved = {**MAIN[1], "goals": [[0.5, 0.5, 0.5]] * 20}
    v = verdict(tmp_path, {"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "significant": True},
                results([MAIN[0], moved, *MAIN[2:]]))
    assert v.status == NOT_RUN and "different goals" in v.ours


def test_a_filter_pools_the_sweeps(tmp_path: Path) -> None:
    sweep = {"eval": {"episodes": 20, "time_limit": 0.4}, "grid": {"controller": [GOAL, ORIENT]}}
    res = {"claims": {"name": "claims", "sweeps": {
        "center": {"cells": [cell({"controller": GOAL}, sv(20)), cell({"controller": ORIENT}, sv(20))]},
        "left": {"cells": [cell({"controller": GOAL}, sv(10)), cell({"controller": ORIENT}, sv(19))]}}}}
    kw: dict[str, Any] = {"sweeps": {"center": sweep, "left": sweep}, "paired": None}
    v = verdict(tmp_path, {"kind": "at_least", "each": {}, "success": 80}, res, **kw)
    assert v.status == NOT_REPRODUCED and "controller=mpc-goal: 75.0" in v.ours and "(30/40)" in v.ours
    assert "controller=mpc-orientation: 97.5" in v.ours
    v = verdict(tmp_path, {"kind": "at_least", "each": {"sweep": "center"}, "success": 80}, res, **kw)
    assert v.status == REPRODUCED


def test_a_claim_reads_another_study(tmp_path: Path) -> None:
    check = {"kind": "greater", "a": {"study": "pessimism_isp_pwp", "controller": "cvmpc"}, "b": c(0, ORIENT)}
    res = {**results(), "pessimism_isp_pwp": json.loads((ROOT / "docs/study/pessimism_isp_pwp.json").read_text())}
    v = verdict(tmp_path, check, res)
    isp = next(cl for cl in res["pessimism_isp_pwp"]["sweeps"]["main"]["cells"]
               if cl["values"]["controller"] == "cvmpc")  # the shipped JSON's cell, against 10/20
    assert v.status == (REPRODUCED if isp["rate"] > 0.5 else NOT_REPRODUCED)
    assert f"({isp['successes']}/{isp['n']})" in v.ours
    assert verdict(tmp_path, check).status == NOT_RUN


def test_every_shipped_study_states_its_claims() -> None:
    for name in study_names():
        st = load_study(name)
        assert st.claims, name
        assert all(cl.text.endswith(".") for cl in st.claims), name


@pytest.mark.parametrize(("claim", "field", "words"), [
    ({"text": "x"}, "paper.claims[0].check", "needs a check"),
    ({"text": "", "check": {"kind": "best_at", "at": {}}}, "paper.claims[0].text", "non-empty string"),
    ({"text": "x", "check": {"kind": "best_at", "at": {}}, "year": 1}, "paper.claims[0].year", "unknown key"),
    ({"text": "x", "check": {"kind": "about", "cell": {}}}, "paper.claims[0].check.kind", "unknown kind"),
    ({"text": "x", "check": {"kind": "below", "cell": {}, "success": 50, "by": 3}}, "paper.claims[0].check.by",
     "unknown key for kind below"),
    ({"text": "x", "check": {"kind": "below", "cell": {}}}, "paper.claims[0].check.success", "needs 'success'"),
    ({"text": "x", "check": {"kind": "below", "cell": {}, "success": 150}}, "paper.claims[0].check.success",
     "[0, 100]"),
    ({"text": "x", "check": {"kind": "below", "cell": {}, "each": {}, "success": 5}}, "paper.claims[0].check",
     "one of 'cell'"),
    ({"text": "x", "check": {"kind": "below", "cell": {"lam": 1}, "success": 5}}, "paper.claims[0].check.cell.lam",
     "not a grid key"),
    ({"text": "x", "check": {"kind": "below", "cell": {"controller": "cvmpc"}, "success": 5}},
     "paper.claims[0].check.cell.controller", "not a value of 'controller'"),
    ({"text": "x", "check": {"kind": "below", "cell": {"sweep": "left"}, "success": 5}},
     "paper.claims[0].check.cell.sweep", "sweep"),
    ({"text": "x", "check": {"kind": "greater", "a": {"study": "no_such"}, "b": {}}},
     "paper.claims[0].check.a.study", "no study 'no_such'"),
    ({"text": "x", "check": {"kind": "greater", "a": {"controller": GOAL}, "b": c(0, ORIENT), "metric": "v_max"}},
     "paper.claims[0].check.a", "one cell"),
    ({"text": "x", "check": {"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "metric": "speed"}},
     "paper.claims[0].check.metric", "unknown metric"),
    ({"text": "x", "check": {"kind": "greater", "a": c(0, GOAL), "b": c(1, ORIENT), "significant": True}},
     "paper.claims[0].check.significant", "differing only in 'controller'"),
    ({"text": "x", "check": {"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT), "significant": "yes"}},
     "paper.claims[0].check.significant", "true or false"),
    ({"text": "x", "check": {"kind": "within", "a": c(0, GOAL), "b": c(0, ORIENT), "by": 0}},
     "paper.claims[0].check.by", "> 0"),
    ({"text": "x", "check": {"kind": "order", "cells": [c(0, GOAL)]}}, "paper.claims[0].check.cells",
     "two or more"),
    ({"text": "x", "check": {"kind": "best_at", "among": {"seed": 0}, "at": {"seed": 1}}},
     "paper.claims[0].check.at", "none of the cells"),
])
def test_bad_claims_name_file_and_field(tmp_path: Path, claim: dict[str, Any], field: str, words: str) -> None:
    p = study_yaml(tmp_path, [claim])
    with pytest.raises(ConfigError) as ei:
        load_study(p)
    assert ei.value.field == field and ei.value.path == p and words in str(ei.value)


def test_significant_needs_a_paired_study(tmp_path: Path) -> None:
    p = study_yaml(tmp_path, [{"text": "x", "check": {"kind": "greater", "a": c(0, GOAL), "b": c(0, ORIENT),
                                                      "significant": True}}], paired=None)
    with pytest.raises(ConfigError) as ei:
        load_study(p)
    assert ei.value.field == "paper.claims[0].check.significant" and "'paired' study" in str(ei.value)


def test_report_on_the_pessimism_json_states_the_verdicts(tmp_path: Path) -> None:
    """The report of the shipped pessimism study states each claim's verdict as the JSON's own cells
    decide it (success against the claim's bar, the exact McNemar p of the discordant goals, the
    metrics' means), so a re-run study that changes a verdict changes the report."""
    (tmp_path / "study").mkdir()
    shutil.copy(ROOT / "docs/study/pessimism_isp_pwp.json", tmp_path / "study")
    md = write_report(tmp_path).read_text()
    rows = [ln for ln in md.splitlines() if ln.startswith("| ")]
    cells = {c["values"]["controller"]: c for c in json.loads((ROOT / "docs/study/pessimism_isp_pwp.json")
                                                              .read_text())["sweeps"]["main"]["cells"]}
    isp_c, pwp_c = cells["cvmpc"], cells["cvmpc-pwp"]

    def ours(cl: dict[str, Any]) -> str:
        lo, hi = cl["ci95"]
        return f"{100 * cl['rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({cl['successes']}/{cl['n']})"

    def status(ok: bool) -> str:
        return "| reproduced |" if ok else "| **not reproduced** |"

    got: list[bool] = []
    isp = next(r for r in rows if r.startswith("| Initial-state pessimism (ISP, cvmpc) succeeds"))
    got.append(100 * isp_c["rate"] >= 95)
    assert isp.endswith(f"| {ours(isp_c)} {status(got[-1])}") and "| controller=cvmpc: 100.0 % |" in isp
    pwp = next(r for r in rows if r.startswith("| Over-pessimism makes point-wise pessimism (PWP) succeed"))
    got.append(100 * pwp_c["rate"] < 50)
    assert pwp.endswith(f"| {ours(pwp_c)} {status(got[-1])}") and "< 50" in pwp
    more = next(r for r in rows if r.startswith("| ISP succeeds more often than PWP."))
    p = mcnemar_exact(isp_c["success_vector"], pwp_c["success_vector"]).p_value
    got.append(isp_c["successes"] > pwp_c["successes"] and p < ALPHA)
    assert f"paired p = {p:.3g} |" in more and more.endswith(status(got[-1]))
    for words, metric in (("they tilt the tray less", "alpha_max_deg"), ("a lower peak speed", "v_max"),
                          ("a lower peak angular speed", "omega_max")):
        row = next(r for r in rows if words in r)
        ma, mb = isp_c[metric], pwp_c[metric]  # the shipped JSON's own figures
        got.append(ma["mean"] > mb["mean"])
        assert row.endswith(status(got[-1])), row
        if metric == "alpha_max_deg":
            assert f"A {ma['mean']:.2f} ± {ma['sem']:.2f} deg vs B {mb['mean']:.2f} ± {mb['sem']:.2f} deg" in row
    # the summary at the top: one row per study, linked; the studies not run say so, claim by claim
    head = md[:md.index('<a id="pessimism_isp_pwp">')]
    verdicts = [r.endswith("| reproduced |") for r in rows if r.count("|") > 5 and r.endswith(
        ("| reproduced |", "| **not reproduced** |")) and "(#" not in r]
    ok, bad = sum(verdicts), len(verdicts) - sum(verdicts)
    assert (ok, bad) == (sum(got), len(got) - sum(got))  # the six claims, as decided above
    assert "| [Initial-state against point-wise pessimism (paper appendix, fig:pwp_isp)](#pessimism_isp_pwp) " \
           f"| {ok} | {bad} | 0 |" in head
    for name in study_names():
        assert f"](#{name}) |" in head and f'<a id="{name}"></a>' in md
    n_pending = sum(len(load_study(n).claims) for n in study_names() if n != "pessimism_isp_pwp")
    assert f"| all | {ok} | {bad} | {n_pending} | |" in head
    baselines = md[md.index('<a id="baselines">'):]
    assert "| success of controller=mpc-orientation ≥ 80 % | high (figure only) | – | not run |" in baselines
