"""Position references for the tracker: piecewise-linear waypoints ``(n, 5)`` of
``[t_s, x, y, z, f_press]`` (world NED, m; ``f_press`` an upward force in N that the tracker
adds to its thrust, for pressing against a ceiling). Before the first and after the last
waypoint the reference holds; in between the velocity is the segment slope. With
``tracker.reference_blend_s > 0`` each corner is a parabolic blend (the velocity continuous), so
that the control law, and the compensation's derivative of it, have no step at a waypoint."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

__all__ = ["Waypoints", "hover_reference", "reference_at", "reference_state_at",
           "waypoints_record"]


@njit(cache=True, _nrt=False)
def _segment_velocity(table: np.ndarray, j: int, i: int) -> float:
    """Rate of column ``i`` (0-2: position axes; 3: the pressing force) on segment ``j``
    (waypoint ``j`` to ``j + 1``; ``-1`` and ``n - 1``: the holds before and after)."""
    n = table.shape[0]
    if j < 0 or j >= n - 1:
        return 0.0
    return (table[j + 1, 1 + i] - table[j, 1 + i]) / (table[j + 1, 0] - table[j, 0])


@njit(cache=True, _nrt=False)
def _corner_blend(table: np.ndarray, j: int, blend: float) -> float:
    """The blend's duration at waypoint ``j``: ``blend``, at most each adjacent segment's."""
    n = table.shape[0]
    b = blend
    if j > 0:
        b = min(b, table[j, 0] - table[j - 1, 0])
    if j < n - 1:
        b = min(b, table[j + 1, 0] - table[j, 0])
    return b


@njit(cache=True, _nrt=False)
def reference_state_at(t: float, table: np.ndarray, blend: float, p_d: np.ndarray,
                       v_d: np.ndarray, a_d: np.ndarray, right: bool) -> tuple[float, float]:
    """Position ``p_d``, velocity ``v_d`` and acceleration ``a_d`` of the reference at ``t``;
    returns ``(f_press, its rate)``.

    Piecewise linear through the waypoints, holding before the first and after the last; with
    ``blend > 0`` each corner is a parabolic blend of that duration centred on its waypoint
    (velocity continuous, acceleration ``dv / blend`` inside the blend). With ``blend = 0``
    the velocity jumps at a waypoint; there ``right`` picks the segment that starts at it
    (the one-sided slope a derivative of the control law follows, so that it never straddles
    the corner), otherwise the one that ends there."""
    n = table.shape[0]
    for j in range(n):
        b = _corner_blend(table, j, blend)
        if b > 0.0 and abs(t - table[j, 0]) < 0.5 * b:
            tau = t - (table[j, 0] - 0.5 * b)
            f, f_rate = 0.0, 0.0
            for i in range(4):
                vb = _segment_velocity(table, j - 1, i)
                va = _segment_velocity(table, j, i)
                x = table[j, 1 + i] - 0.5 * b * vb + vb * tau + (va - vb) * tau * tau / (2.0 * b)
                v = vb + (va - vb) * tau / b
                if i < 3:
                    p_d[i], v_d[i], a_d[i] = x, v, (va - vb) / b
                else:
                    f, f_rate = x, v
            return f, f_rate
    if n == 1 or t < table[0, 0] or (t == table[0, 0] and not right):
        j = -1
    elif t > table[n - 1, 0] or (t == table[n - 1, 0] and right):
        j = n - 1
    else:
        j = 0
        while (table[j + 1, 0] <= t) if right else (table[j + 1, 0] < t):
            j += 1
    f, f_rate = 0.0, 0.0
    for i in range(4):
        v = _segment_velocity(table, j, i)
        x = table[0, 1 + i] if j < 0 else table[j, 1 + i] + v * (t - table[j, 0])
        if i < 3:
            p_d[i], v_d[i], a_d[i] = x, v, 0.0
        else:
            f, f_rate = x, v
    return f, f_rate


@njit(cache=True, _nrt=False)
def reference_at(t: float, table: np.ndarray, p_d: np.ndarray, v_d: np.ndarray,
                 a_d: np.ndarray, blend: float) -> float:
    """The reference ``p_d``, ``v_d``, ``a_d`` at ``t`` (:func:`reference_state_at`; at a
    sharp corner the segment that ends there); returns the pressing force (N)."""
    return reference_state_at(t, table, blend, p_d, v_d, a_d, False)[0]


def hover_reference(position_world_m: np.ndarray) -> np.ndarray:
    """A constant reference at ``position_world_m``."""
    return np.array([[0.0, *np.asarray(position_world_m, dtype=float), 0.0]])


class Waypoints(NamedTuple):
    """Waypoints of the position reference (one vehicle; a batch has a leading vehicle axis,
    zero-padded to the longest)."""

    points: np.ndarray  # (R, 5) [t_s, x, y, z, f_press_N]
    n: int          # int: how many rows are waypoints
    blend: float    # s: parabolic blend of each corner (0: sharp corners)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Waypoints:
        """The scenario's reference, blended as ``cfg.tracker`` says."""
        return waypoints_record(scenario.reference, cfg.tracker.reference_blend_s)


def waypoints_record(points: np.ndarray, blend: float = 0.0) -> Waypoints:
    pts = np.asarray(points, dtype=float)
    return Waypoints(pts, int(pts.shape[0]), float(blend))

