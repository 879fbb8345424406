"""Figures of a sweep: success against one grid key (a line, or bars for names), a heatmap over
two keys, bars over the cells otherwise; every success with its 95 % Wilson interval."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cvmpc_ros.evaluation.sweep import value_label


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def heatmap_grid(keys: Sequence[str], cells: Sequence[tuple[Mapping[str, Any], Mapping[str, Any], str]]
                 ) -> tuple[list[Any], list[Any], np.ndarray]:
    """(rows: the first key's values, columns: the second's, success [%] per (row, column); nan where
    no cell) of cells over two grid keys, the values in their first-seen order."""
    rows = list(dict.fromkeys(v[keys[0]] for v, _, _ in cells))
    cols = list(dict.fromkeys(v[keys[1]] for v, _, _ in cells))
    grid = np.full((len(rows), len(cols)), np.nan)
    for v, s, _ in cells:
        grid[rows.index(v[keys[0]]), cols.index(v[keys[1]])] = 100.0 * s["rate"]
    return rows, cols, grid


def plot_sweep(keys: Sequence[str], cells: Sequence[tuple[Mapping[str, Any], Mapping[str, Any], str]],
               path: str | Path, title: str) -> Path:
    """Plot ``cells`` — (grid values, :func:`~cvmpc_ros.evaluation.sweep.cell_stats`, name) each —
    into the PNG ``path``: a heatmap of success [%] over two grid keys (rows the first key), a
    line (numbers) or bars (names) over one, bars over the cell names for none or more than two."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if len(keys) == 2:
        rows, cols, grid = heatmap_grid(keys, cells)
        fig, ax = plt.subplots(figsize=(1.2 * len(cols) + 2.5, 0.8 * len(rows) + 2))
        im = ax.imshow(grid, vmin=0, vmax=100, cmap="viridis", origin="lower", aspect="auto")
        for r in range(len(rows)):
            for c in range(len(cols)):
                if np.isfinite(grid[r, c]):
                    ax.text(c, r, f"{grid[r, c]:.0f}", ha="center", va="center",
                            color="white" if grid[r, c] < 60 else "black")
        ax.set_xticks(range(len(cols)), [value_label(c) for c in cols])
        ax.set_yticks(range(len(rows)), [value_label(r) for r in rows])
        ax.set_xlabel(keys[1])
        ax.set_ylabel(keys[0])
        fig.colorbar(im, ax=ax, label="success [%]")
    else:
        if len(keys) == 1:
            xs = [v[keys[0]] for v, _, _ in cells]
            labels = [value_label(x) for x in xs]
            xlabel = keys[0]
        else:
            xs, labels, xlabel = [n for _, _, n in cells], [n for _, _, n in cells], "cell"
        rate = np.array([100.0 * s["rate"] for _, s, _ in cells])
        lo = np.array([100.0 * s["ci95"][0] for _, s, _ in cells])
        hi = np.array([100.0 * s["ci95"][1] for _, s, _ in cells])
        err = np.clip(np.vstack([rate - lo, hi - rate]), 0.0, None)  # 100 %: hi - rate may round below 0
        fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(cells) + 2), 4))
        if len(keys) == 1 and all(_is_number(x) for x in xs):
            order = np.argsort(np.asarray(xs, dtype=float))
            x = np.asarray(xs, dtype=float)[order]
            ax.errorbar(x, rate[order], yerr=err[:, order], marker="o", capsize=4)
        else:
            pos = np.arange(len(cells))
            ax.bar(pos, rate, yerr=err, capsize=4, color="tab:blue", alpha=0.8)
            ax.set_xticks(pos, labels, rotation=30 if max(len(t) for t in labels) > 8 else 0, ha="right")
        ax.set_ylim(0, 105)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("success [%] (95 % Wilson interval)")
        ax.grid(alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
