"""``cvmpc train``: fit the value (or one-step cost) ensemble on a labelled transition dataset."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np


def register(sub: Any) -> None:
    p = sub.add_parser(
        "train",
        help="train a value-function ensemble on a labelled dataset",
        description=(
            "Fit an ensemble of K value functions to DATASET (a .npz written by 'cvmpc label') "
            "by the Bellman error (paper Eq. 1), each member independently initialised and fed "
            "its own minibatches; or, with --target cost, the one-step cost ensemble of the "
            "mpc-learned-cost baseline. Writes MODEL/model.safetensors, MODEL/model.json and "
            "MODEL/training.png. Defaults come from config/learning.yaml (section 'train')."
        ),
    )
    p.add_argument("dataset", type=Path, help="transition dataset (.npz)")
    p.add_argument("-o", "--output", type=Path, required=True, help="model directory to write")
    p.add_argument("--config", type=Path, default=None, help="learning YAML (default config/learning.yaml)")
    p.add_argument("--obs", choices=("full", "vel_acc_rot", "vel_acc", "rot"), default=None,
                   help="observation set (default from the config: rot)")
    p.add_argument("--ensemble", type=int, default=None, metavar="K", help="ensemble size (default 80)")
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--gamma", type=float, default=None, help="discount per control step (default 0.99)")
    p.add_argument("--hidden", type=int, nargs="+", default=None, help="hidden sizes (default 32 32)")
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--device", default=None, help="torch device (cpu, cuda)")
    p.add_argument("--target", choices=("value", "cost"), default=None,
                   help="value: Bellman (Eq. 1); cost: regress the one-step cost label")
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads (1: measured fastest when anything else runs beside it)")
    p.add_argument("--force", action="store_true", help="replace an existing model in MODEL")
    p.add_argument("--quiet", action="store_true", help="no per-epoch lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from cvmpc_ros.devices import check_device
    from cvmpc_ros.errors import InputError
    from cvmpc_ros.learning.dataset import TransitionDataset
    from cvmpc_ros.learning.model_io import META_FILE, WEIGHTS_FILE, save_model
    from cvmpc_ros.learning.training import EpochReport, ensemble_summary, load_train_config, train_value_ensemble

    out: Path = args.output
    if not args.force and ((out / META_FILE).exists() or (out / WEIGHTS_FILE).exists()):
        raise InputError(f"a model already exists in {out}; pass --force to replace it")
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a directory")
    if args.threads < 1:
        raise InputError("--threads must be >= 1")
    cfg = load_train_config(args.config)
    overrides: dict[str, Any] = {
        "obs_set": args.obs, "ensemble_size": args.ensemble, "epochs": args.epochs, "gamma": args.gamma,
        "hidden": None if args.hidden is None else tuple(args.hidden), "batch_size": args.batch_size,
        "lr": args.lr, "seed": args.seed, "device": args.device, "target": args.target}
    cfg = dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
    check_device(cfg.device)
    torch.set_num_threads(args.threads)

    ds = TransitionDataset.load(args.dataset)
    print(f"dataset {args.dataset}: {ds.summary()}")
    print(f"training {cfg.kind}: K={cfg.ensemble_size} hidden={list(cfg.hidden)} obs={cfg.obs_set} "
          f"gamma={cfg.gamma} epochs={cfg.epochs} batch={cfg.batch_size} lr={cfg.lr} seed={cfg.seed} "
          f"device={cfg.device} threads={args.threads}")

    def progress(r: EpochReport) -> None:
        if not args.quiet:
            lo, hi = float(np.min(r.loss_per_member)), float(np.max(r.loss_per_member))
            print(f"epoch {r.epoch:4d}/{r.epochs}  loss {r.loss:.4e}  (members {lo:.2e} .. {hi:.2e})  "
                  f"{r.elapsed_s:7.1f} s", flush=True)

    res = train_value_ensemble(ds, config=cfg, progress=progress)
    summary = ensemble_summary(res.model, ds)
    training = {
        **cfg.to_dict(),
        "threads": args.threads,
        "wall_s": res.wall_s,
        "steps": res.steps,
        "final_loss": float(res.history[-1].mean()),
        "dataset": os.fspath(args.dataset),
        "n_transitions": len(ds),
        "n_episodes": ds.n_episodes,
        "n_slips": ds.n_slips,
        "summary": summary,
    }
    meta_path = save_model(out, res.model, kind=cfg.kind, gamma=cfg.gamma, dataset_sha256=res.dataset_sha256,
                           training=training, overwrite=args.force)
    png = plot_training(res.history, res.model, ds, out / "training.png",
                        title=f"{cfg.kind} K={cfg.ensemble_size} obs={cfg.obs_set} ({args.dataset.name})")
    print(f"trained in {res.wall_s:.1f} s ({res.steps} steps); value on data: mean {summary['value_mean']:.4f}, "
          f"member std {summary['member_std_mean']:.4f}")
    print(f"wrote {meta_path}, {out / WEIGHTS_FILE}, {png}")
    sys.stdout.flush()
    return 0


def plot_training(history: np.ndarray, model: Any, ds: Any, path: Path, title: str) -> Path:
    """Loss per epoch (member mean and 10-90 % band) and the learned value against steps-to-end
    for slip and successful episodes (member mean +- std)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    ep = np.arange(1, history.shape[0] + 1)
    ax0.plot(ep, history.mean(1), label="member mean")
    ax0.fill_between(ep, np.percentile(history, 10, axis=1), np.percentile(history, 90, axis=1), alpha=0.3,
                     label="members 10-90 %")
    ax0.set_yscale("log")
    ax0.set_xlabel("epoch")
    ax0.set_ylabel("loss [cost units²]")
    ax0.grid(alpha=0.3)
    ax0.legend()
    vals = model.evaluate_states(torch.as_tensor(ds.x, device=model.device)).cpu().numpy()  # (K, T)
    to_end = np.zeros(len(ds), dtype=np.int64)
    slip_ep = np.zeros(len(ds), dtype=bool)
    for e in np.unique(ds.episode):
        m = np.flatnonzero(ds.episode == e)
        to_end[m] = np.arange(len(m))[::-1]
        slip_ep[m] = bool(np.any(ds.c[m] > 0))
    for mask, name in ((slip_ep, "slip episodes"), (~slip_ep, "successful episodes")):
        if not mask.any():
            continue
        steps = np.unique(to_end[mask])
        mean = np.array([vals[:, mask & (to_end == s)].mean() for s in steps])
        std = np.array([vals[:, mask & (to_end == s)].std(0).mean() for s in steps])
        ax1.plot(steps, mean, label=f"{name} (mean)")
        ax1.fill_between(steps, mean - std, mean + std, alpha=0.3)
    ax1.set_xlabel("transitions to the end of the episode")
    ax1.set_ylabel("V (ensemble mean ± member std)")
    ax1.grid(alpha=0.3)
    ax1.legend()
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
