"""Motion in the report: an animated side view (GIF) of a flight.

The view is the world ``x``-``z`` plane (NED: up is ``-z``, drawn upward), with each case's
vehicle drawn as its rotor arm along the body ``x`` axis (length ``2 arm_m``) and the tool
from the CoM to the tip, rotated by the logged attitude, the ceiling profile when there is
one, and the time. Frames every ``frame_s`` of simulated time, played at ``fps``. The static
part (axes, ticks, the ceiling) is drawn once and each frame redraws only the moving lines on
a copy of it (matplotlib's blitting); the frames share one palette and are written as a GIF
with Pillow (which comes with matplotlib), atomically.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from aphi.model.frames import rotations_zyx
from aphi.sim.log import SimLog

__all__ = ["side_view_animation"]

COLORS = ("#d4a017", "#7b2d8b", "#2a7ab0", "#c0392b")


def side_view_animation(
    logs: dict[str, SimLog], path: Path, arm_m: float, tip_body_m: np.ndarray,
    ceiling: np.ndarray | None = None, frame_s: float = 0.1, fps: int = 10,
    title: str = "", progress: Callable[[float], None] | None = None,
) -> Path:
    """Write the animated side view of ``logs`` (one drawing per case) to ``path`` (GIF)."""
    import matplotlib

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt
    from PIL import Image

    from aphi.report.outputs import atomic_write_bytes

    first = next(iter(logs.values()))
    t = first.t
    dt = float(t[1] - t[0]) if len(t) > 1 else frame_s
    step = max(1, round(frame_s / dt))
    frames = list(range(0, len(t), step))
    r_tip = np.asarray(tip_body_m, dtype=float)
    data = {}
    for name, log in logs.items():
        R = rotations_zyx(log["eta"])
        p = log["p"]
        arm = np.einsum("kij,j->ki", R, np.array([arm_m, 0.0, 0.0]))
        tip = p + np.einsum("kij,j->ki", R, r_tip)
        data[name] = (p, arm, tip)
    xs = np.concatenate([d[0][:, 0] for d in data.values()] + [d[2][:, 0] for d in data.values()])
    zs = np.concatenate([d[0][:, 2] for d in data.values()] + [d[2][:, 2] for d in data.values()])
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=80)
    pad = 0.35
    ax.set_xlim(float(np.nanmin(xs)) - pad, float(np.nanmax(xs)) + pad)
    ax.set_ylim(float(np.nanmin(-zs)) - pad, float(np.nanmax(-zs)) + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("height -z (m)")
    if ceiling is not None:
        ax.fill_between(ceiling[:, 0], -ceiling[:, 1], -ceiling[:, 1] + 0.1, color="0.8")
        ax.plot(ceiling[:, 0], -ceiling[:, 1], color="k", lw=1.0)
    lines = {}
    for (name, _), c in zip(data.items(), COLORS, strict=False):
        body, = ax.plot([], [], color=c, lw=3, label=name, animated=True)
        tool, = ax.plot([], [], color=c, lw=1.2, animated=True)
        lines[name] = (body, tool)
    label = ax.text(0.01, 0.95, "", transform=ax.transAxes, va="top", animated=True)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title, fontsize=10)

    def draw(j: int) -> list:
        k = frames[j]
        for name, (p, arm, tip) in data.items():
            body, tool = lines[name]
            body.set_data([p[k, 0] - arm[k, 0], p[k, 0] + arm[k, 0]],
                          [-(p[k, 2] - arm[k, 2]), -(p[k, 2] + arm[k, 2])])
            tool.set_data([p[k, 0], tip[k, 0]], [-p[k, 2], -tip[k, 2]])
        label.set_text(f"t = {t[k]:.1f} s")
        return [*(x for pair in lines.values() for x in pair), label]

    fig.canvas.draw()                                  # the static part, once
    background = fig.canvas.copy_from_bbox(fig.bbox)   # type: ignore[attr-defined]
    images = []
    for j in range(len(frames)):
        fig.canvas.restore_region(background)          # type: ignore[attr-defined]
        for artist in draw(j):
            ax.draw_artist(artist)
        rgba = np.asarray(fig.canvas.buffer_rgba())    # type: ignore[attr-defined]
        images.append(Image.fromarray(np.ascontiguousarray(rgba[..., :3])))
        if progress is not None:
            progress((j + 1) / len(frames))
    palette = images[0].quantize(colors=64)
    gif = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    buf = io.BytesIO()
    gif[0].save(buf, format="GIF", save_all=True, append_images=gif[1:],
                duration=max(1, round(1000 / fps)), loop=0)
    atomic_write_bytes(Path(path), buf.getvalue())
    plt.close(fig)
    return Path(path)
