"""Sweep figures: a metric against one parameter (mean and spread band over everything else)
and heatmaps over two parameters."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["heatmap", "metric_vs_param"]


def _grouped(rows: list[dict[str, Any]], key: str, metric: str) -> tuple[np.ndarray, ...]:
    ok = [r for r in rows if r["status"] == "ok"]
    xs = sorted({float(r[key]) for r in ok})
    mean, lo, hi = [], [], []
    for x in xs:
        v = np.array([r[metric] for r in ok if float(r[key]) == x], dtype=float)
        mean.append(v.mean())
        lo.append(v.mean() - v.std())
        hi.append(v.mean() + v.std())
    return np.array(xs), np.array(mean), np.array(lo), np.array(hi)


def metric_vs_param(rows: list[dict[str, Any]], key: str, metric: str, path: Path,
                    prediction: Callable[[np.ndarray], np.ndarray] | None = None,
                    prediction_label: str = "analytic prediction", title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, m, lo, hi = _grouped(rows, key, metric)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.fill_between(x, lo, hi, alpha=0.25, color="tab:blue", label="simulated: mean +- std")
    ax.plot(x, m, "o-", color="tab:blue", label="simulated: mean")
    if prediction is not None:
        xx = np.linspace(x.min(), x.max(), 200)
        ax.plot(xx, prediction(xx), "k--", label=prediction_label)
    ax.set_xlabel(key)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def heatmap(rows: list[dict[str, Any]], kx: str, ky: str, metric: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    xs = sorted({float(r[kx]) for r in ok})
    ys = sorted({float(r[ky]) for r in ok})
    grid = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            v = [r[metric] for r in ok if float(r[kx]) == x and float(r[ky]) == y]
            if v:
                grid[i, j] = float(np.mean(v))
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [f"{x:.3g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:.3g}" for y in ys])
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    fig.colorbar(im, ax=ax, label=metric)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
