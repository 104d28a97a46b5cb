"""Position references for the tracker: piecewise-linear waypoints ``(n, 5)`` of
``[t_s, x, y, z, f_press]`` (world NED, m; ``f_press`` an upward force in N that the tracker
adds to its thrust, for pressing against a ceiling). Before the first and after the last
waypoint the reference holds; in between the velocity is the segment slope and the
feed-forward acceleration is 0."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import copy_into

__all__ = ["Waypoints", "hover_reference", "reference_at", "waypoints_at", "waypoints_record"]


@njit(cache=True)
def reference_at(t: float, table: np.ndarray, p_d: np.ndarray, v_d: np.ndarray) -> float:
    """Write the reference position ``p_d`` and velocity ``v_d`` at time ``t``; return the
    pressing force (N)."""
    n = table.shape[0]
    v_d[:] = 0.0
    if t <= table[0, 0] or n == 1:
        copy_into(p_d, table[0, 1:4])
        return table[0, 4]
    if t >= table[n - 1, 0]:
        copy_into(p_d, table[n - 1, 1:4])
        return table[n - 1, 4]
    j = 0
    while table[j + 1, 0] < t:
        j += 1
    dt = table[j + 1, 0] - table[j, 0]
    a = (t - table[j, 0]) / dt
    for i in range(3):
        p_d[i] = (1.0 - a) * table[j, 1 + i] + a * table[j + 1, 1 + i]
        v_d[i] = (table[j + 1, 1 + i] - table[j, 1 + i]) / dt
    return (1.0 - a) * table[j, 4] + a * table[j + 1, 4]


def hover_reference(position_world_m: np.ndarray) -> np.ndarray:
    """A constant reference at ``position_world_m``."""
    return np.array([[0.0, *np.asarray(position_world_m, dtype=float), 0.0]])


class Waypoints(NamedTuple):
    """Waypoints of the position reference (one vehicle; a batch has a leading vehicle axis,
    zero-padded to the longest)."""

    points: Any     # (R, 5) [t_s, x, y, z, f_press_N]
    n: Any          # int: how many rows are waypoints


def waypoints_record(points: np.ndarray) -> Waypoints:
    pts = np.asarray(points, dtype=float)
    return Waypoints(pts, int(pts.shape[0]))


@njit(cache=True)
def waypoints_at(b: Any, i: int) -> Waypoints:
    return Waypoints(b.points[i], b.n[i])
