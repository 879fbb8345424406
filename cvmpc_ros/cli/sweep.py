"""``cvmpc sweep``: a grid of evaluation runs (one eval JSON per cell), resumable, local or on Ray."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

#: --ray without an address
LOCAL = "local"


def add_engine_args(p: argparse.ArgumentParser, workers_default: int = 1) -> None:
    """--workers and --ray, shared with ``cvmpc study``."""
    p.add_argument("--workers", type=int, default=workers_default,
                   help="processes for the episodes (and the CPUs of a local Ray instance)")
    p.add_argument("--ray", nargs="?", const=LOCAL, default=None, metavar="ADDRESS",
                   help="run every episode as a Ray task: on a local Ray instance started here (--ray), or on "
                        "the cluster at ADDRESS (e.g. 'auto' or 'ray://head:10001'); the results are those of "
                        "the local run for the same seeds")


def engine_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {"workers": args.workers, "use_ray": args.ray is not None,
            "ray_address": None if args.ray in (None, LOCAL) else args.ray}


def register(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid of evaluations (one eval JSON per cell), resumable, local or on Ray",
        description=(
            "Run the grid of SPEC (a YAML file: 'eval' holds cvmpc eval's options, 'grid' maps some of "
            "them to lists of values; every combination is a cell) and write each cell into DIR as "
            "'<key>=<value>_...json', with the schema of 'cvmpc eval --json'. Cells already in DIR are "
            "skipped, so an interrupted sweep resumes where it stopped. With 'collect' and 'train' "
            "sections (cvmpc collect's and train's options; grid keys 'collect.KEY', 'train.KEY'), a "
            "cell whose controller has a value-ensemble term runs on a model trained from its own "
            "demonstrations, each distinct pipeline once, cached in DIR by the hash of its settings. "
            "See cvmpc_ros/evaluation/sweep.py for the format."
        ),
    )
    p.add_argument("spec", type=Path, help="sweep spec (YAML)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory of the cell JSONs")
    p.add_argument("--episodes", type=int, default=None, help="episodes per cell (overrides the spec's)")
    add_engine_args(p)
    p.add_argument("--plot", action="store_true",
                   help="DIR/sweep.png: success over one grid key (line or bars), a heatmap over two")
    p.set_defaults(func=run)


def progress_printer() -> tuple[Any, Any]:
    """(on_episode, on_cell) callbacks that print one line per episode and per cell."""
    from cvmpc_ros.cli.eval import episode_line
    from cvmpc_ros.evaluation.sweep import cell_stats

    def on_episode(cell: Any, i: int, r: Any) -> None:
        print(f"[{cell.name}] {episode_line(i, r)}", flush=True)

    def on_cell(o: Any, k: int, n: int) -> None:
        s = cell_stats(o.summary)
        state = "wrote" if o.ran else "have"
        print(f"cell {k}/{n} {state} {o.path}: success {s['successes']}/{s['n']}", flush=True)

    return on_episode, on_cell


def run(args: argparse.Namespace) -> int:
    from cvmpc_ros.evaluation.sweep import cell_stats, cells, load_sweep_spec, run_sweep, summary_table

    spec = load_sweep_spec(args.spec)
    n = len(cells(spec))
    on_episode, on_cell = progress_printer()
    result = run_sweep(spec, args.out, episodes=args.episodes, on_episode=on_episode, on_cell=on_cell,
                       log=lambda s: print(s, flush=True), **engine_kwargs(args))
    print(f"sweep {args.spec}: {n} cells in {args.out} ({len(result.ran)} run now)")
    for line in summary_table(result):
        print(line)
    if args.plot:
        from cvmpc_ros.evaluation.sweep_plot import plot_sweep

        png = plot_sweep(spec.keys, [(o.cell.values, cell_stats(o.summary), o.cell.name) for o in result.outcomes],
                         args.out / "sweep.png", f"{args.spec.stem}: success")
        print(f"wrote {png}")
    sys.stdout.flush()
    return 0
