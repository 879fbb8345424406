"""cvmpc eval --sequence M: goal sequences from one reset as an evaluation mode.

The seeds and goals of the sequences (deterministic, distinct across sequences and --seed, the
workspace's min_distance from where the tray starts each goal), the one-line errors of bad
--sequence values, and real lockstep runs through the CLI: the records' sequence / index, each
goal's t_min from where the previous goal left the tray, sequence 0's first goal equal to the
episode mode's episode 0, and a pool of 2 workers giving what 1 gives.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.evaluation.runner import EvalConfig, sequence_jobs, sequence_seed, start_position


def _cfg(**kw: Any) -> EvalConfig:
    return EvalConfig(**{"controller": "mpc-friction", "object": "cube", "episodes": 10, "seed": 0, **kw})


def _timing_free(d: dict[str, Any]) -> dict[str, Any]:
    """An eval JSON without the measured MPC step times."""
    d = json.loads(json.dumps(d))
    d["metrics"].pop("step_ms")
    for e in d["episodes"]:
        e.pop("step_ms")
    return d


# --- seeds and goals -----------------------------------------------------------------------------

def test_sequence_seed_derivation() -> None:
    assert sequence_seed(0, 0) == 0 and sequence_seed(0, 3) == 3
    assert sequence_seed(2, 5) == 2 * 100_003 + 5
    seeds = {sequence_seed(s, k) for s in range(4) for k in range(50)}
    assert len(seeds) == 4 * 50
    for bad in ((-1, 0), (0, -1), (0, 100_003)):
        with pytest.raises(ValueError):
            sequence_seed(*bad)


@pytest.mark.parametrize("start", ["center", "left"])
def test_sequence_goals_derivation(start: str) -> None:
    from cvmpc_ros.control.workspace import load_workspace
    from cvmpc_ros.evaluation.sequence import sequence_goals

    ws = load_workspace()
    cfg = _cfg(episodes=10, seed=1, start=start)
    jobs = sequence_jobs(cfg, 4)
    assert [k for k, _, _ in jobs] == [0, 1, 2]
    assert [len(g) for _, _, g in jobs] == [4, 4, 2]  # ceil(10 / 4) sequences, the last shorter
    assert [s for _, s, _ in jobs] == [sequence_seed(1, k) for k in range(3)]
    assert jobs == sequence_jobs(cfg, 4)  # deterministic
    p0 = start_position(start)
    for _, s, goals in jobs:
        # sequence_goals' goals of the sequence's seed; the shorter last one is the full one's start
        assert np.array_equal(np.array(goals), np.array(sequence_goals(4, s, start)[:len(goals)]))
        prev = p0
        for g in map(np.array, goals):
            assert ws.contains(g)
            assert np.linalg.norm(g - prev) >= ws.min_distance  # from where the tray starts the goal
            if start == "left":
                assert g[1] <= ws.left_start_goal_y_max
            prev = g
    # distinct across sequences and across --seed
    other = sequence_jobs(_cfg(episodes=10, seed=2, start=start), 4)
    all_goals = [tuple(g) for jb in (jobs, other) for _, _, goals in jb for g in goals]
    assert len(set(all_goals)) == len(all_goals) == 20
    # sequence lengths: the goals come in order; M >= episodes gives one sequence
    assert sum(len(g) for _, _, g in sequence_jobs(_cfg(episodes=7), 2)) == 7
    assert [len(g) for _, _, g in sequence_jobs(_cfg(episodes=3), 10)] == [3]


# --- the command line ----------------------------------------------------------------------------

@pytest.mark.parametrize(("argv", "words"), [
    (["--sequence", "1"], "--sequence must be >= 2"),
    (["--sequence", "0"], "--sequence must be >= 2"),
    (["--sequence", "-3"], "--sequence must be >= 2"),
    (["--sequence", "2", "--seed", "-1"], "--seed must be >= 0"),
])
def test_bad_sequence_is_one_line_and_exit_code_2(argv: list[str], words: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert cvmpc(["eval", "--controller", "mpc-friction", "--episodes", "4", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and "Traceback" not in err[0], err


def test_sequence_not_an_int_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ei:
        cvmpc(["eval", "--controller", "mpc-friction", "--sequence", "two"])
    assert ei.value.code == 2
    assert "--sequence" in capsys.readouterr().err


def test_help_documents_sequence(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cvmpc(["eval", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--sequence M" in out and "100003" in out and "last one shorter" in out


# --- real runs -----------------------------------------------------------------------------------

def test_sequence_run_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two goals from one reset (the demonstrator, 3 s each): the records, t_min from where goal 0
    left the tray, and goal 0 = the episode mode's episode 0 (same goal, noise seed, bounds)."""
    pytest.importorskip("mujoco")
    from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE
    from cvmpc_ros.objects import load_object
    from sim_bridge.scene import load_physics_config

    seq, ep = tmp_path / "seq.json", tmp_path / "ep.json"
    common = ["eval", "--controller", "mpc-friction", "--seed", "0", "--time-limit", "3"]
    assert cvmpc([*common, "--sequence", "2", "--episodes", "2", "--json", str(seq)]) == 0
    out = capsys.readouterr().out
    assert "sequence   0 goal  0:" in out and "sequence   0 goal  1:" in out  # progress per goal
    r = json.loads(seq.read_text())
    assert r["sequence_length"] == 2 and r["n_episodes"] == 2 and r["motion_bounds"] is True
    keys = list(r)
    assert keys.index("motion_bounds") < keys.index("sequence_length") < keys.index("n_episodes")
    e0, e1 = r["episodes"]
    assert (e0["sequence"], e0["index"], e1["sequence"], e1["index"]) == (0, 0, 0, 1)
    _, _, goals = sequence_jobs(_cfg(episodes=2), 2)[0]
    assert [e0["goal"], e1["goal"]] == goals
    assert e0["reached"] and e1["reached"], (e0, e1)
    # goal 1's t_min is of the line from where goal 0 left the tray (within the goal tolerance of
    # goal 0), not from the start configuration
    a_max = load_object("cube").mu * load_physics_config().gravity
    d1 = a_max * (e1["t_min_s"] / 2) ** 2  # t_min = 2 sqrt(d / a_max)
    g0, g1 = np.array(goals[0]), np.array(goals[1])
    assert abs(d1 - np.linalg.norm(g1 - g0)) <= GOAL_TOLERANCE, (d1, np.linalg.norm(g1 - g0))
    assert abs(d1 - np.linalg.norm(g1 - start_position())) > 3 * GOAL_TOLERANCE  # 10 cm for these goals
    assert math.isclose(a_max * (e0["t_min_s"] / 2) ** 2, np.linalg.norm(g0 - start_position()), abs_tol=1e-3)
    # the first goal of sequence 0 after the reset is episode 0 of the episode mode (--seed 0)
    assert cvmpc([*common, "--episodes", "1", "--json", str(ep)]) == 0
    first = _timing_free(json.loads(ep.read_text()))["episodes"][0]
    mine = {k: v for k, v in _timing_free(r)["episodes"][0].items() if k not in ("sequence", "index")}
    assert mine == first


def test_sequences_on_two_workers_equal_one(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Three goals as sequences of 2 (2 and 1) of the goal-only controller, 0.4 s each: on a pool
    of 2 workers, with a line per goal as it finishes, the JSON of 1 worker."""
    pytest.importorskip("mujoco")
    runs = {}
    for w in (1, 2):
        path = tmp_path / f"w{w}.json"
        assert cvmpc(["eval", "--controller", "mpc-goal", "--seed", "4", "--time-limit", "0.4", "--episodes", "3",
                      "--sequence", "2", "--workers", str(w), "--json", str(path)]) == 0
        out = capsys.readouterr().out
        assert sorted(line.split(":")[0] for line in out.splitlines() if line.startswith("sequence ")) == [
            "sequence   0 goal  0", "sequence   0 goal  1", "sequence   1 goal  0"]
        runs[w] = _timing_free(json.loads(path.read_text()))
    assert runs[1] == runs[2]
    eps = runs[1]["episodes"]
    assert [(e["sequence"], e["index"]) for e in eps] == [(0, 0), (0, 1), (1, 0)]
    assert [e["goal"] for e in eps] == [g for _, _, gs in sequence_jobs(_cfg(episodes=3, seed=4), 2) for g in gs]
