"""PNG plots of evaluation runs (matplotlib, headless)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from cvmpc_ros.evaluation.metrics import GOAL_TOLERANCE, SLIP_LIMIT, EpisodeResult


def plot_episodes(episodes: Sequence[EpisodeResult], path: str | Path, title: str) -> Path:
    """Tilt, tray speed, slip and goal distance over time for the episodes that kept a trace."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traced = [(i, e) for i, e in enumerate(episodes) if e.trace.get("t")]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    rows = (("tilt_deg", "tilt [deg]"), ("speed", "||v|| [m/s]"), ("slip_mm", "slip [mm]"),
            ("dist", "goal distance [m]"))
    for i, e in traced:
        label = f"ep {i}: {'ok' if e.success else e.failure}"
        for ax, (key, _) in zip(axes, rows, strict=True):
            ax.plot(e.trace["t"], e.trace[key], label=label)
    for ax, (_, ylabel) in zip(axes, rows, strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[2].axhline(SLIP_LIMIT * 1e3, color="r", ls="--", lw=1, label="slip limit")
    axes[3].axhline(GOAL_TOLERANCE, color="g", ls="--", lw=1)
    axes[0].legend(fontsize=8, ncol=2)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
