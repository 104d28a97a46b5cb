"""Sweep figures: a metric against one parameter (mean and spread band over everything else)
and heatmaps over two parameters."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from aphi.report.outputs import save_figure

__all__ = ["heatmap", "metric_vs_param", "sweep_figures"]


MAX_LEVELS = 20
"""A parameter with more distinct values (random/LHS sampling) is binned into this many."""


def _numeric(rows: list[dict[str, Any]], key: str) -> tuple[np.ndarray, list[str] | None]:
    """The values of ``key`` as numbers, and the category labels when they are strings or
    booleans (then the numbers are category indices)."""
    vals = [r[key] for r in rows]
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
        return np.array(vals, dtype=float), None
    # rows read back from Parquet hold lists as their JSON text
    text = [v if isinstance(v, str) else json.dumps(v) for v in vals]
    labels = list(dict.fromkeys(text))            # in the order of the samples
    return np.array([labels.index(t) for t in text], dtype=float), labels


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
    return [_numeric(ok, k)[0] for k in keys]


def _labels(rows: list[dict[str, Any]], key: str) -> list[str] | None:
    return _numeric([r for r in rows if r["status"] == "ok"], key)[1]


def _grouped(rows: list[dict[str, Any]], key: str, metric: str) -> tuple[np.ndarray, ...]:
    x, v = _ok(rows, key, metric)
    idx, centres = _levels(x)
    keep = [j for j in range(centres.size) if np.any(idx == j)]
    mean = np.array([v[idx == j].mean() for j in keep])
    std = np.array([v[idx == j].std() for j in keep])
    return centres[keep], mean, mean - std, mean + std


def sweep_figures(spec: Any, rows: list[dict[str, Any]], out: Path,
                  before: Callable[[str], None] | None = None,
                  after: Callable[[str], None] | None = None) -> list[str]:
    """Each metric against the first parameter, and a heatmap over the first two; file
    names (none if no sample succeeded). ``before(name)`` and ``after(name)`` are called
    around the writing of each file (the sweep's manifest lists it first)."""
    def note(hook: Callable[[str], None] | None, name: str) -> None:
        if hook is not None:
            hook(name)

    if not any(r["status"] == "ok" for r in rows):
        return []
    keys = [p.key for p in spec.param]
    files = []
    for metric in spec.metrics:
        safe = metric.replace("/", "_")
        name = f"{safe}_vs_{keys[0]}.png"
        note(before, name)
        metric_vs_param(rows, keys[0], metric, out / name)
        note(after, name)
        files.append(name)
        if len(keys) >= 2:
            name = f"{safe}_heatmap.png"
            note(before, name)
            heatmap(rows, keys[0], keys[1], metric, out / name)
            note(after, name)
            files.append(name)
    return files


def metric_vs_param(rows: list[dict[str, Any]], key: str, metric: str, path: Path,
                    prediction: Callable[[np.ndarray], np.ndarray] | None = None,
                    prediction_label: str = "analytic prediction", title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, m, lo, hi = _grouped(rows, key, metric)
    labels = _labels(rows, key)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.fill_between(x, lo, hi, alpha=0.25, color="tab:blue", label="simulated: mean +- std")
    ax.plot(x, m, "o-", color="tab:blue", label="simulated: mean")
    if prediction is not None:
        xx = np.linspace(x.min(), x.max(), 200)
        ax.plot(xx, prediction(xx), "k--", label=prediction_label)
    if labels is not None:
        ax.set_xticks(range(len(labels)), labels)
    ax.set_xlabel(key)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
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
    lx, ly = _labels(rows, kx), _labels(rows, ky)
    ax.set_xticks(range(len(xs)), [lx[int(x)] if lx else f"{x:.3g}" for x in xs], rotation=60,
                  fontsize=7)
    ax.set_yticks(range(len(ys)), [ly[int(y)] if ly else f"{y:.3g}" for y in ys])
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    fig.colorbar(im, ax=ax, label=metric)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path
