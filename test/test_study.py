"""cvmpc study: the shipped study specs validate; a tiny study runs end to end (real episodes) into
its JSON and docs/study.md, which --report regenerates from the JSONs alone; the statistics."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.errors import ConfigError
from cvmpc_ros.evaluation.stats import mcnemar_exact, sign_test_p, wilson_interval
from cvmpc_ros.evaluation.study import comparisons, load_study, study_names
from cvmpc_ros.evaluation.sweep import cells, model_plan

TINY = {
    "title": "Tiny study",
    "description": "two controllers on the same goals",
    "paired": "controller",
    "sweeps": {"main": {"eval": {"episodes": 2, "time_limit": 0.4, "seed": 3},
                        "grid": {"controller": ["mpc-goal", "mpc-orientation"]}}},
    "paper": {"note": "A beats B", "source": "Fig. 0", "cells": [{"values": {"controller": "mpc-goal"},
                                                                  "success": 95.0}]},
}


def write(tmp: Path, data: dict[str, Any], name: str = "tiny.yaml") -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


# --- statistics --------------------------------------------------------------------------------

def test_wilson_interval() -> None:
    lo, hi = wilson_interval(10, 20)
    assert (lo, hi) == (pytest.approx(0.2993, abs=1e-4), pytest.approx(0.7007, abs=1e-4))
    lo, hi = wilson_interval(0, 2)
    assert lo == 0.0 and hi == pytest.approx(0.6576, abs=1e-4)
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-4)  # not empty at n successes
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_sign_test_and_mcnemar() -> None:
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(0, 6) == pytest.approx(2 / 64)
    assert sign_test_p(5, 1) == pytest.approx(2 * 7 / 64)
    assert sign_test_p(3, 3) == 1.0
    a = [True] * 8 + [False, False]
    b = [True, True, False, False, False, False, False, False, True, False]
    c = mcnemar_exact(a, b)
    assert (c.n, c.successes_a, c.successes_b, c.only_a, c.only_b) == (10, 8, 3, 6, 1)
    assert c.p_value == pytest.approx(sign_test_p(6, 1)) and c.p_value < 0.13
    with pytest.raises(ValueError):
        mcnemar_exact([True], [True, False])


# --- the shipped studies -----------------------------------------------------------------------

EXPECTED = {"kxlambda_value", "kxlambda_learned_cost", "baselines", "pessimism_isp_pwp", "observations",
            "biased_demonstrator", "generalisation_objects", "generalisation_household"}


def test_every_paper_experiment_has_a_study() -> None:
    assert EXPECTED <= set(study_names())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_shipped_study_validates(name: str) -> None:
    st = load_study(name)
    assert st.title and st.paper_note and st.paper_source
    for _, spec in st.sweeps:
        cs = cells(spec)
        assert cs and all(c.eval["episodes"] >= 20 for c in cs)
        for c in cs:  # a CV-MPC cell trains its model from the study's demonstrations
            plan = model_plan(c)
            has_term = c.eval["controller"] in ("cvmpc", "cvmpc-pwp", "mpc-learned-cost")
            assert (plan is not None) == has_term
            if plan is not None:
                assert plan.train["target"] == ("cost" if c.eval["controller"] == "mpc-learned-cost" else "value")


def test_shipped_studies_hold_the_papers_numbers() -> None:
    obs = load_study("observations")
    got = {(c.values["train.obs"], c.values["start"]): c.success for c in obs.paper_cells}
    assert got == {("full", "center"): 100.0, ("vel_acc_rot", "center"): 100.0, ("vel_acc", "center"): 5.0,
                   ("rot", "center"): 100.0, ("full", "left"): 28.33, ("vel_acc_rot", "left"): 56.67,
                   ("vel_acc", "left"): 5.0, ("rot", "left"): 66.67}
    kv = load_study("kxlambda_value")
    assert [dict(c.values) for c in kv.paper_cells] == [{"members": 80, "lam": 20.0}]
    spec = dict(kv.sweeps)["main"]
    assert spec.keys == ("members", "lam") and len(cells(spec)) == 36
    assert all(c.eval["episodes"] == 20 for c in cells(spec))
    assert all(c.eval["episodes"] == 60 for c in cells(dict(load_study("baselines").sweeps)["main"]))
    gen = load_study("generalisation_objects")
    objs = [c.values["object"] for c in cells(dict(gen.sweeps)["main"])]
    assert objs[0] == "cube_real" and len(objs) == 9 and "73.3–88.3 %" in gen.paper_note
    assert all(c.collect[0]["object"] == "cube_real" for c in cells(dict(gen.sweeps)["main"]))
    biased = cells(dict(load_study("biased_demonstrator").sweeps)["main"])
    mus = {Path(c.eval["object"]).stem: c.collect[0]["mu"] for c in biased}
    assert set(mus.values()) == {0.6} and len(mus) == 4  # one demonstrator belief, four true mu
    # the studies on the shipped models' demonstrations share one collection; the observation sets
    # are trained on the paper's 50 centre demonstrations alone (the left start stays unseen)
    def keys(name: str) -> set[str]:
        return {p.data_key for _, s in load_study(name).sweeps for c in cells(s) if (p := model_plan(c)) is not None}

    shared = keys("kxlambda_value")
    assert len(shared) == 1
    assert keys("kxlambda_learned_cost") == keys("baselines") == keys("pessimism_isp_pwp") == shared
    assert len(keys("observations")) == 1 and keys("observations") != shared
    (oc,) = {tuple(c.collect[0].items()) for _, s in obs.sweeps for c in cells(s)}
    assert dict(oc)["start"] == "center" and dict(oc)["episodes"] == 50
    assert len(keys("biased_demonstrator")) == 4  # one collection per true mu


def test_episodes_scale() -> None:
    st = load_study("baselines", episodes_scale=0.05)
    assert all(c.eval["episodes"] == 3 for _, s in st.sweeps for c in cells(s))
    st = load_study("biased_demonstrator", episodes_scale=0.01)
    assert all(c.eval["episodes"] == 1 for _, s in st.sweeps for c in cells(s))


# --- errors ------------------------------------------------------------------------------------

@pytest.mark.parametrize(("change", "field", "words"), [
    ({"colour": 1}, "colour", "unknown key"),
    ({"title": ""}, "title", "non-empty string"),
    ({"sweeps": {}}, "sweeps", "non-empty mapping"),
    ({"paired": "seed"}, "paired", "grid key"),
    ({"sweeps": {"main": {"eval": {"controller": "mpc-goal", "episodes": 0}}}}, "sweeps.main.eval.episodes", ">= 1"),
    ({"paper": {"cells": [{"values": {"controller": "cvmpc"}, "success": 50}]}}, "paper.cells[0].values",
     "not a cell"),
    ({"paper": {"cells": [{"values": {"controller": "mpc-goal"}, "success": 150}]}}, "paper.cells[0].success",
     "[0, 100]"),
    ({"paper": {"year": 2024}}, "paper.year", "unknown key"),
])
def test_study_errors(tmp_path: Path, change: dict[str, Any], field: str, words: str) -> None:
    p = write(tmp_path, {**TINY, **change})
    with pytest.raises(ConfigError) as ei:
        load_study(p)
    assert ei.value.field == field and ei.value.path == p and words in str(ei.value)


def test_unknown_study_is_exit_code_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cvmpc(["study", "no_such_study"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown study" in err[0] and "baselines" in err[0]


# --- a tiny study, end to end --------------------------------------------------------------------

def test_tiny_study_runs_and_report_regenerates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write(tmp_path, TINY)
    docs, work = tmp_path / "docs", tmp_path / "work"
    assert cvmpc(["study", str(spec), "--docs", str(docs), "--work", str(work)]) == 0
    out = capsys.readouterr().out
    assert out.count("episode ") >= 4 and "wrote" in out
    d = json.loads((docs / "study" / "tiny.json").read_text())
    assert d["name"] == "tiny" and d["command"].startswith("cvmpc study ") and d["command"].endswith("tiny.yaml")
    cs = d["sweeps"]["main"]["cells"]
    assert [c["name"] for c in cs] == ["controller=mpc-goal", "controller=mpc-orientation"]
    for c in cs:
        assert c["n"] == 2 and len(c["success_vector"]) == 2 and c["ci95"][0] <= c["rate"] <= c["ci95"][1]
        assert Path(c["file"]).is_file()
    assert cs[0]["goals"] == cs[1]["goals"]  # same seed: the same goals, so a paired comparison
    (comp,) = d["comparisons"]
    assert comp["a"] == "controller=mpc-goal" and comp["b"] == "controller=mpc-orientation" and comp["n"] == 2
    assert 0.0 <= comp["p_value"] <= 1.0
    assert (docs / "study" / "tiny.png").stat().st_size > 1000
    md = (docs / "study.md").read_text()
    assert "## Tiny study" in md and "**Paper (Fig. 0):** A beats B" in md and "| 95.0 |" in md
    assert f"`{d['command']}`" in md and "| mpc-goal | 2 |" in md and "(study/tiny.png)" in md
    assert "Paired on the same goals" in md
    # what ran it: this checkout's commit (whether it had uncommitted changes), and when
    import subprocess

    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=Path(__file__).parent).stdout.strip()
    prov = d["provenance"]
    assert prov["commit"] == head and isinstance(prov["dirty"], bool) and len(prov["date"]) == 10
    assert (f"Run on commit `{head[:10]}`" if head else "outside a git checkout") in md
    # how long it took, and that none of its cells came from an earlier run
    assert prov["wall_s"] > 0.0 and (prov["cells_run"], prov["cells_resumed"]) == (2, 0)
    assert f", in {prov['wall_s'] / 60.0:.0f} min." in md
    assert "## Not run yet" in md and "| `cvmpc study baselines` |" in md  # shipped studies without a JSON
    # the page comes from the JSONs alone
    (docs / "study.md").unlink()
    assert cvmpc(["study", "--report", "--docs", str(docs)]) == 0
    assert (docs / "study.md").read_text() == md
    # a rerun finds every cell and runs no episode
    capsys.readouterr()
    assert cvmpc(["study", str(spec), "--docs", str(docs), "--work", str(work)]) == 0
    assert "episode " not in capsys.readouterr().out
    prov = json.loads((docs / "study" / "tiny.json").read_text())["provenance"]
    assert (prov["cells_run"], prov["cells_resumed"]) == (0, 2)
    assert "(2 of 2 cells resumed from an earlier run)" in (docs / "study.md").read_text()
    # scaled episodes go to their own cells and say so
    assert cvmpc(["study", str(spec), "--docs", str(docs), "--work", str(work), "--episodes-scale", "0.5"]) == 0
    assert (work / "tiny-x0.5" / "main" / "controller=mpc-goal.json").is_file()
    d = json.loads((docs / "study" / "tiny.json").read_text())
    assert d["sweeps"]["main"]["cells"][0]["n"] == 1 and d["command"].endswith("--episodes-scale 0.5")
    assert "not the paper's counts" in (docs / "study.md").read_text()


def test_comparisons_pair_cells_that_differ_in_the_key_only(tmp_path: Path) -> None:
    data = {**TINY, "sweeps": {"main": {"eval": {"episodes": 2, "time_limit": 0.4},
                                        "grid": {"seed": [0, 1], "controller": ["mpc-goal", "mpc-orientation"]}}},
            "paper": {}}
    st = load_study(write(tmp_path, data))

    def cell(seed: int, ctrl: str, succ: list[bool], goals: list[list[float]]) -> dict[str, Any]:
        return {"name": f"seed={seed}_controller={ctrl}", "values": {"seed": seed, "controller": ctrl},
                "success_vector": succ, "goals": goals}

    g0, g1 = [[0.1, 0.2, 0.3]] * 2, [[0.3, 0.2, 0.1]] * 2
    res = comparisons(st, {"main": [cell(0, "mpc-goal", [True, True], g0),
                                    cell(0, "mpc-orientation", [False, True], g0),
                                    cell(1, "mpc-goal", [True, False], g1),
                                    cell(1, "mpc-orientation", [True, False], [[0.0, 0.0, 0.0]] * 2)]})
    assert len(res) == 2
    assert res[0]["others"] == {"seed": 0} and (res[0]["only_a"], res[0]["only_b"]) == (1, 0)
    assert res[0]["p_value"] == pytest.approx(1.0) and not math.isnan(res[0]["p_value"])
    assert res[1]["skipped"] == "the cells ran different goals"
