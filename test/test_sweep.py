"""cvmpc sweep: spec validation, cell names, resume, the model pipeline, and Ray against the pool.

The episodes are real lockstep MuJoCo episodes, made cheap: the goal-only controller ``mpc-goal``
for 0.4 s (20 control periods), so they end by the time limit; what is compared is every number
of the episode (tilt, speed, slip, goal) except the measured MPC step times.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from cvmpc_ros.cli.main import main as cvmpc
from cvmpc_ros.errors import ConfigError, InputError
from cvmpc_ros.evaluation.sweep import cell_name, cells, load_sweep_spec, model_plan, run_sweep

TINY = {"eval": {"controller": "mpc-goal", "episodes": 2, "time_limit": 0.4, "seed": 0}, "grid": {"seed": [3, 4]}}


def write_spec(tmp: Path, data: dict[str, Any], name: str = "spec.yaml") -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def untimed(path: Path) -> str:
    """A cell JSON without its timing fields (the measured MPC step times), as canonical text."""
    d = json.loads(path.read_text())
    d["metrics"].pop("step_ms")
    for e in d["episodes"]:
        e.pop("step_ms")
    return json.dumps(d, sort_keys=True)


# --- the spec ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("data", "field", "words"), [
    ({**TINY, "grids": {}}, "grids", "unknown section"),
    ({"eval": {"controller": "mpc-goal", "episode": 2}}, "eval.episode", "unknown key"),
    ({"eval": {"controller": "mpc-goal", "episodes": "two"}}, "eval.episodes", "expected an integer"),
    ({"eval": {"controller": "mpc-goal", "episodes": 0}}, "eval.episodes", "must be >= 1"),
    ({"eval": {"controller": "mpc-goal", "start": "right"}}, "eval.start", "not one of"),
    ({"eval": {"controller": "mpc-goal"}, "grid": {"lam": []}}, "grid.lam", "non-empty list"),
    ({"eval": {"controller": "mpc-goal"}, "grid": {"lam": 2.0}}, "grid.lam", "non-empty list"),
    ({"eval": {"controller": "mpc-goal"}, "grid": {"lam": [1.0, "x"]}}, "grid.lam[1]", "expected a finite number"),
    ({"eval": {"controller": "mpc-goal"}, "grid": {"seed": [1, 1]}}, "grid.seed", "listed twice"),
    ({"eval": {"controller": "mpc-goal"}, "grid": {"colour": [1]}}, "grid.colour", "not a key"),
    ({"eval": {"controller": "mpc-goal"}, "grid": {"train.obs": ["rot"]}}, "grid.train.obs", "no train section"),
    ({"eval": {"controller": "no-such-controller"}}, "eval.controller", "unknown controller"),
    ({"eval": {"controller": "mpc-goal", "object": "no_such_object"}}, "eval.object", "unknown object"),
    ({"eval": {"controller": "mpc-goal", "lam": 2.0}}, "eval.controller", "no value ensemble"),
    ({"eval": {"controller": "mpc-goal", "robot": "no_such_robot"}}, "eval.robot", "unknown robot"),
    ({"eval": {"object": "cube"}}, "eval.controller", "missing required"),
    ({"eval": {"controller": "cvmpc"}, "train": {"obs": "rot"}}, "train", "needs a collect section"),
    ({"eval": {"controller": "cvmpc"}, "collect": {"episodes": 1}, "train": {"obs": "nose"}}, "train.obs",
     "not one of"),
    ({"eval": {"controller": "cvmpc"}, "collect": {"object": "{colour}"}, "train": {}}, "collect.object",
     "not an eval key"),
    ({"eval": {"controller": "cvmpc"}, "collect": [], "train": {}}, "collect", "non-empty list"),
    ({"eval": {"controller": "cvmpc", "model": "x"}, "collect": {"episodes": 1}, "train": {}}, "eval.model",
     "no eval.model"),
])
def test_spec_errors_name_the_file_and_the_key(tmp_path: Path, data: dict[str, Any], field: str, words: str) -> None:
    p = write_spec(tmp_path, data)
    with pytest.raises(ConfigError) as ei:
        load_sweep_spec(p)
    assert ei.value.field == field
    assert ei.value.path == p
    assert words in str(ei.value)


def test_bad_spec_is_one_line_and_exit_code_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write_spec(tmp_path, {"eval": {"controller": "mpc-goal"}, "grid": {"lam": []}})
    assert cvmpc(["sweep", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "grid.lam" in err[0] and str(p) in err[0]
    assert not (tmp_path / "out").exists()


def test_cell_names(tmp_path: Path) -> None:
    assert cell_name({}) == "all"
    assert cell_name({"members": 80, "lam": 20.0}) == "members=80_lam=20"
    assert cell_name({"lam": 0.5, "train.obs": "vel_acc"}) == "lam=0.5_train.obs=vel_acc"
    assert cell_name({"object": "/x/y/cube_real.yaml", "start": "left"}) == "object=cube_real_start=left"
    assert cell_name({"mu": None}) == "mu=None"
    spec = load_sweep_spec(write_spec(tmp_path, {"eval": {"controller": "mpc-goal"},
                                                 "grid": {"start": ["center", "left"], "seed": [0, 1, 2]}}))
    names = [c.name for c in cells(spec)]
    assert names == [f"start={s}_seed={k}" for s in ("center", "left") for k in (0, 1, 2)]
    assert [c.eval["seed"] for c in cells(spec)] == [0, 1, 2] * 2
    # two values with one name: refused at load
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "cube.yaml").write_text((Path(__file__).parents[1] / "config/objects/cube.yaml").read_text())
    with pytest.raises(ConfigError, match="share the name"):
        load_sweep_spec(write_spec(tmp_path, {"eval": {"controller": "mpc-goal"},
                                              "grid": {"object": ["a/cube.yaml", "b/cube.yaml"]}}))


def test_model_hash_follows_file_contents_not_paths(tmp_path: Path) -> None:
    from cvmpc_ros.evaluation.sweep import file_identity

    root = Path(__file__).parents[1] / "config"
    assert file_identity("controller", "mpc-friction") == file_identity("controller",
                                                                          str(root / "controllers/mpc-friction.yaml"))
    assert file_identity("object", "cube") == file_identity("object", str(root / "objects/cube.yaml"))
    assert file_identity("object", "cube") != file_identity("object", "small_cube")
    ctrl = tmp_path / "demo.yaml"
    ctrl.write_text(f"base: {root / 'controllers/mpc-friction.yaml'}\n")
    a = file_identity("controller", str(ctrl))
    ctrl.write_text(f"base: {root / 'controllers/mpc-friction.yaml'}\ngoal: {{approach_speed: 0.5}}\n")
    b = file_identity("controller", str(ctrl))
    assert a["name"] == b["name"] == "demo" and a["sha256"] != b["sha256"]
    # the spec's data hash: the same for a name and its path, another for another demonstrator
    def key(ctrl_value: str) -> str:
        spec = load_sweep_spec(write_spec(tmp_path, {"eval": {"controller": "cvmpc"}, "train": {},
                                                     "collect": {"controller": ctrl_value}}))
        plan = model_plan(cells(spec)[0])
        assert plan is not None
        return plan.data_key

    assert key("mpc-friction") == key(str(root / "controllers/mpc-friction.yaml")) != key(str(ctrl))


def test_relative_paths_and_templates_resolve_against_the_spec(tmp_path: Path) -> None:
    (tmp_path / "objs").mkdir()
    obj = tmp_path / "objs" / "slippery.yaml"
    obj.write_text("name: slippery\nshape: box\nsize: [0.05, 0.05, 0.05]\nmass: 0.05\nmu: 0.2\n")
    spec = load_sweep_spec(write_spec(tmp_path, {
        "eval": {"controller": "cvmpc"}, "collect": {"object": "{object}", "mu": 0.6}, "train": {"obs": "rot"},
        "grid": {"object": ["objs/slippery.yaml", "cube"]}}))
    cs = cells(spec)
    assert [c.name for c in cs] == ["object=slippery", "object=cube"]
    assert cs[0].eval["object"] == str(obj.resolve()) and cs[0].collect[0]["object"] == str(obj.resolve())
    assert cs[1].collect[0]["object"] == "cube"


# --- running -----------------------------------------------------------------------------------

def count_episodes(**kw: Any) -> tuple[list[str], int]:
    n = 0

    def on_episode(cell: Any, i: int, r: Any) -> None:
        nonlocal n
        n += 1

    res = run_sweep(on_episode=on_episode, log=lambda s: None, **kw)
    return res.ran, n


@pytest.fixture(scope="module")
def serial_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """TINY run in this process: (spec, out)."""
    tmp = tmp_path_factory.mktemp("serial")
    spec = write_spec(tmp, TINY)
    ran, n = count_episodes(spec=load_sweep_spec(spec), out=tmp / "out")
    assert ran == ["seed=3", "seed=4"] and n == 4
    return spec, tmp / "out"


def test_cells_are_eval_jsons(serial_sweep: tuple[Path, Path]) -> None:
    _spec, out = serial_sweep
    assert sorted(p.name for p in out.iterdir()) == ["seed=3.json", "seed=4.json"]
    a, b = (json.loads((out / f"seed={s}.json").read_text()) for s in (3, 4))
    for d, seed in ((a, 3), (b, 4)):
        assert d["controller"] == "mpc-goal" and d["seed"] == seed and d["n_episodes"] == 2
        assert d["time_limit_s"] == pytest.approx(0.4)
        assert {"success_rate", "metrics", "distribution", "failures", "tracking"} <= set(d)
        assert d["sweep"]["values"] == {"seed": seed} and d["sweep"]["cell"] == f"seed={seed}"
        assert len(d["episodes"]) == 2 and all(math.isfinite(e["v_max"]) and e["v_max"] > 0 for e in d["episodes"])
    assert a["episodes"][0]["goal"] != b["episodes"][0]["goal"]  # the seed draws the goals


def test_resume_runs_only_the_missing_cells(serial_sweep: tuple[Path, Path], tmp_path: Path) -> None:
    spec, out = serial_sweep
    part = tmp_path / "part"
    part.mkdir()
    (part / "seed=3.json").write_text((out / "seed=3.json").read_text())
    (part / ".seed=4.json.tmp").write_text('{"interrupted": ')  # a cell cut off while being written
    ran, n = count_episodes(spec=load_sweep_spec(spec), out=part)
    assert ran == ["seed=4"] and n == 2
    assert untimed(part / "seed=4.json") == untimed(out / "seed=4.json")
    ran, n = count_episodes(spec=load_sweep_spec(spec), out=part)
    assert ran == [] and n == 0
    # a cell made with other settings is not taken for this one
    with pytest.raises(InputError, match="other settings"):
        count_episodes(spec=load_sweep_spec(spec), out=part, episodes=1)
    # a cell written before a setting existed ran with its default: still this cell
    d = json.loads((part / "seed=4.json").read_text())
    del d["sweep"]["config"]["robot"]
    (part / "seed=4.json").write_text(json.dumps(d))
    assert count_episodes(spec=load_sweep_spec(spec), out=part) == ([], 0)


def test_interrupted_sweep_resumes(tmp_path: Path) -> None:
    """A sweep stopped by Ctrl-C after its first cell leaves only complete cells; the rerun runs the rest."""
    import signal
    import subprocess
    import sys
    import time

    spec = write_spec(tmp_path, {**TINY, "grid": {"seed": [3, 4, 5, 6]}})
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cvmpc_ros.cli.main", "sweep", str(spec), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "seed=3.json").is_file():
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before its first cell"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted" in err
    done = sorted(p.name for p in out.glob("*.json"))
    assert "seed=3.json" in done and len(done) < 4  # stopped part-way, only whole cells
    for f in out.glob("*.json"):
        json.loads(f.read_text())
    ran, n = count_episodes(spec=load_sweep_spec(spec), out=out)
    assert ran == [f"seed={k}" for k in (3, 4, 5, 6) if f"seed={k}.json" not in done] and n == 2 * len(ran)
    assert len(list(out.glob("*.json"))) == 4


def test_ray_gives_the_pool_results(serial_sweep: tuple[Path, Path], tmp_path: Path) -> None:
    spec, out = serial_sweep
    pool, ray_out = tmp_path / "pool", tmp_path / "ray"
    ran, n = count_episodes(spec=load_sweep_spec(spec), out=pool, workers=2)
    assert ran == ["seed=3", "seed=4"] and n == 4
    ran, n = count_episodes(spec=load_sweep_spec(spec), out=ray_out, workers=2, use_ray=True)
    assert ran == ["seed=3", "seed=4"] and n == 4
    import ray

    assert not ray.is_initialized()  # the local instance this sweep started is stopped again
    for name in ("seed=3.json", "seed=4.json"):
        assert untimed(ray_out / name) == untimed(pool / name) == untimed(out / name)


def test_ray_cluster_address(serial_sweep: tuple[Path, Path], tmp_path: Path) -> None:
    """--ray ADDRESS: the episodes run on an existing cluster (a head node started here, apart from
    this process), which the sweep connects to and leaves running."""
    from ray.cluster_utils import Cluster

    spec, out = serial_sweep
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 2, "include_dashboard": False})
    try:
        ran, n = count_episodes(spec=load_sweep_spec(spec), out=tmp_path / "c", ray_address=cluster.address)
        assert ran == ["seed=3", "seed=4"] and n == 4
        import ray

        assert not ray.is_initialized()  # disconnected again, the cluster left running:
        ray.init(address=cluster.address, log_to_driver=False)
        try:
            assert ray.cluster_resources().get("CPU") == 2 and all(nd["Alive"] for nd in ray.nodes())
        finally:
            ray.shutdown()
    finally:
        cluster.shutdown()
    for name in ("seed=3.json", "seed=4.json"):
        assert untimed(tmp_path / "c" / name) == untimed(out / name)


def test_cli_summary_and_plot(serial_sweep: tuple[Path, Path], tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    spec, out = serial_sweep
    part = tmp_path / "cli"
    part.mkdir()
    for f in out.glob("*.json"):
        (part / f.name).write_text(f.read_text())
    assert cvmpc(["sweep", str(spec), "--out", str(part), "--plot"]) == 0
    text = capsys.readouterr().out
    assert "(0 run now)" in text and "episode" not in text.split("(0 run now)")[0].split("\n")[-1]
    rows = [line for line in text.splitlines() if line.startswith("seed=")]
    assert len(rows) == 2 and all("[  0.0," in r for r in rows)  # 2 episodes: Wilson interval from 0
    assert (part / "sweep.png").stat().st_size > 1000


def test_trained_models_once_per_distinct_setting(tmp_path: Path) -> None:
    """collect + label + train run once per distinct settings; a controller expecting another
    observation set runs as a variant on the model's."""
    data = {
        "eval": {"controller": "cvmpc", "episodes": 1, "time_limit": 0.2, "members": 2},
        "collect": {"episodes": 1, "time_limit": 0.4, "seed": 5},
        "train": {"ensemble": 2, "epochs": 1, "hidden": [8], "batch_size": 16},
        "grid": {"train.obs": ["rot", "vel_acc_rot"], "lam": [1.0, 5.0]},
    }
    spec = load_sweep_spec(write_spec(tmp_path, data))
    ran, n = count_episodes(spec=spec, out=tmp_path / "out")
    assert len(ran) == 4 and n == 4
    out = tmp_path / "out"
    assert len([d for d in (out / "_data").iterdir()]) == 1  # one collection for both models
    models = sorted(d for d in (out / "_models").iterdir())
    assert len(models) == 2 and not any(d.name.endswith(".partial") for d in models)
    obs = {json.loads((d / "model.json").read_text())["obs_set"]: d for d in models}
    assert set(obs) == {"rot", "vel_acc_rot"}
    cell = json.loads((out / "train.obs=rot_lam=5.json").read_text())
    assert cell["model"] == str(obs["rot"].resolve()) and cell["lam"] == 5.0
    assert cell["controller"].endswith("controller-cvmpc.yaml")  # cvmpc expects vel_acc_rot
    assert json.loads((out / "train.obs=vel_acc_rot_lam=1.json").read_text())["controller"] == "cvmpc"
    os.remove(out / "train.obs=rot_lam=1.json")
    ran, n = count_episodes(spec=spec, out=out)
    assert ran == ["train.obs=rot_lam=1"] and n == 1
    assert len(list((out / "_models").iterdir())) == 2


def test_plots_heatmap_bars_and_lines(tmp_path: Path) -> None:
    import matplotlib.image

    from cvmpc_ros.evaluation.stats import wilson_interval
    from cvmpc_ros.evaluation.sweep_plot import heatmap_grid, plot_sweep

    def st(k: int, n: int) -> dict[str, Any]:
        return {"rate": k / n, "ci95": list(wilson_interval(k, n))}

    two = [({"members": m, "lam": lam}, st(k, 20), "") for (m, lam), k in
           zip([(10, 1.0), (10, 20.0), (80, 1.0), (80, 20.0)], [2, 5, 11, 19], strict=True)][:3]
    rows, cols, grid = heatmap_grid(["members", "lam"], two)
    assert rows == [10, 80] and cols == [1.0, 20.0]
    assert grid[0, 0] == pytest.approx(10.0) and grid[0, 1] == pytest.approx(25.0)
    assert grid[1, 0] == pytest.approx(55.0) and math.isnan(grid[1, 1])
    heat = matplotlib.image.imread(plot_sweep(["members", "lam"], two, tmp_path / "h.png", "K x lambda"))
    # 60/60 too: the Wilson interval's upper end rounds to just below the rate (a negative bar error)
    names = [({"controller": c}, st(k, 60), "") for c, k in (("cvmpc", 60), ("mpc-biased", 30), ("mpc-goal", 3))]
    bars = matplotlib.image.imread(plot_sweep(["controller"], names, tmp_path / "b.png", "baselines"))
    over_lam = [({"lam": x}, st(k, 20), "") for x, k in ((20.0, 19), (1.0, 4))]
    lines = matplotlib.image.imread(plot_sweep(["lam"], over_lam, tmp_path / "l.png", "lambda"))
    for img in (heat, bars, lines):
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300 and img.std() > 0.01
