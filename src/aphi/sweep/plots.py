"""Sweep figures: a metric against one parameter (mean and spread band over everything else)
and heatmaps over two parameters."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["heatmap", "metric_vs_param"]


MAX_LEVELS = 20
"""A parameter with more distinct values (random/LHS sampling) is binned into this many."""


def _levels(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(level index per sample, level centres)``: the distinct values, or equal-width bins."""
    values = np.unique(x)
    if values.size <= MAX_LEVELS:
        return np.searchsorted(values, x), values
    edges = np.linspace(x.min(), x.max(), MAX_LEVELS + 1)
    idx = np.clip(np.digitize(x, edges) - 1, 0, MAX_LEVELS - 1)
    return idx, 0.5 * (edges[:-1] + edges[1:])


def _ok(rows: list[dict[str, Any]], *keys: str) -> list[np.ndarray]:
    ok = [r for r in rows if r["status"] == "ok"]
    return [np.array([float(r[k]) for r in ok]) for k in keys]


def _grouped(rows: list[dict[str, Any]], key: str, metric: str) -> tuple[np.ndarray, ...]:
    x, v = _ok(rows, key, metric)
    idx, centres = _levels(x)
    keep = [j for j in range(centres.size) if np.any(idx == j)]
    mean = np.array([v[idx == j].mean() for j in keep])
    std = np.array([v[idx == j].std() for j in keep])
    return centres[keep], mean, mean - std, mean + std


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

    x, y, v = _ok(rows, kx, ky, metric)
    ix, xs = _levels(x)
    iy, ys = _levels(y)
    total = np.zeros((len(ys), len(xs)))
    count = np.zeros((len(ys), len(xs)))
    np.add.at(total, (iy, ix), v)
    np.add.at(count, (iy, ix), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        grid = np.where(count > 0, total / count, np.nan)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [f"{x:.3g}" for x in xs], rotation=60, fontsize=7)
    ax.set_yticks(range(len(ys)), [f"{y:.3g}" for y in ys])
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    fig.colorbar(im, ax=ax, label=metric)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
