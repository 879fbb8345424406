"""``cvmpc study``: run the paper's experiments (config/studies/) and write docs/study.md."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cvmpc_ros.cli.sweep import add_engine_args, engine_kwargs, progress_printer


def register(sub: Any) -> None:
    p = sub.add_parser(
        "study",
        help="run the paper's experiments (config/studies/) and regenerate docs/study.md",
        description=(
            "Run the sweeps of study NAME (config/studies/NAME.yaml, or a YAML path; 'all': every "
            "study there), write DOCS/study/NAME.json with each cell's success, its 95 %% Wilson "
            "interval and paired comparisons (exact McNemar) beside the paper's numbers, the figures "
            "in DOCS/study/, and regenerate DOCS/study.md from all the study JSONs. The cells go to "
            "WORK/NAME/ (resumable: an interrupted study continues), demonstrations and models to "
            "WORK/_cache/, shared by studies with the same settings. DOCS/study.md checks each paper "
            "claim of the studies (paper.claims) on the JSONs: reproduced, not reproduced or not run. "
            "--report only regenerates DOCS/study.md from the JSONs and the claims."
        ),
    )
    p.add_argument("name", nargs="?", default=None, help="a study name, a study YAML, or 'all'")
    add_engine_args(p)
    p.add_argument("--episodes-scale", type=float, default=1.0, metavar="F",
                   help="episodes per cell times F (at least 1; its cells go to WORK/NAME-xF/): a quick look, "
                        "not the paper's counts")
    p.add_argument("--report", action="store_true",
                   help="only regenerate DOCS/study.md from DOCS/study/*.json and the studies' claims")
    p.add_argument("--docs", type=Path, default=Path("docs"), help="where study.md and study/ go (default docs)")
    p.add_argument("--work", type=Path, default=Path("out/study"), help="cells, demonstrations, models")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.evaluation.study import load_study, run_study, study_names, write_report

    if args.report:
        if args.name is not None:
            raise InputError("--report regenerates the whole page: give no study name")
        print(f"wrote {write_report(args.docs)}")
        return 0
    if args.name is None:
        raise InputError(f"give a study name or 'all' (studies: {', '.join(study_names())}), or --report")
    if not args.episodes_scale > 0:
        raise InputError("--episodes-scale must be > 0")
    names = study_names() if args.name == "all" else [args.name]
    studies = [load_study(n, args.episodes_scale) for n in names]  # every spec checked before any runs
    for st in studies:
        on_episode, on_cell = progress_printer()
        path = run_study(st, docs=args.docs, work=args.work, episodes_scale=args.episodes_scale,
                         on_episode=on_episode, on_cell=on_cell, log=lambda s: print(s, flush=True),
                         **engine_kwargs(args))
        print(f"study {st.name}: {path}")
    return 0
