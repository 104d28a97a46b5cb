"""Scheduled external wrenches (time profiles applied at a point of the body).

A schedule is a float64 array ``(S, 16)``, one row per profile:
``[kind, start_s, duration_s, fx, fy, fz, tx, ty, tz, rx, ry, rz, bx, by, bz, via_tool]``
(``via_tool = 1`` for wrenches applied at the tool tip, which the F/T sensor sees) with the
force and a pure torque in the world frame (N, N m), the application point ``r`` in the body
frame (m, from the CoM) and a pure torque ``b`` in the body frame (N m). For
``kind == TABLE`` the columns ``duration_s`` and ``fx`` hold the first row and the row count
of that profile in the shared wrench table ``(W, 7)`` of rows ``[t_s, fx, fy, fz, tx, ty,
tz]`` (world frame, times relative to ``start_s``, linear interpolation, zero outside).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi.config.models import ToolConfig, WrenchProfileConfig
from aphi.model.plant import add_point_wrench

__all__ = [
    "HALF_SINE", "PULSE", "RAMP", "STEP", "TABLE", "Schedule", "encode_schedule",
    "profile_scale", "schedule_record", "scheduled_wrench",
]

NONE, STEP, PULSE, HALF_SINE, RAMP, TABLE = 0, 1, 2, 3, 4, 5
_KINDS = {"step": STEP, "pulse": PULSE, "half_sine": HALF_SINE, "ramp": RAMP, "table": TABLE}
SCHEDULE_WIDTH = 16


@njit(cache=True, _nrt=False)
def profile_scale(kind: int, t: float, start: float, duration: float) -> float:
    """Dimensionless amplitude of an analytic profile at time ``t`` (s)."""
    s = t - start
    if s < 0.0:
        return 0.0
    if kind == STEP:
        return 1.0
    if kind == PULSE:
        return 1.0 if s < duration else 0.0
    if kind == HALF_SINE:
        return math.sin(math.pi * s / duration) if s < duration else 0.0
    if kind == RAMP:
        return s / duration if s < duration else 1.0
    return 0.0


@njit(cache=True, _nrt=False)
def _table_value(table: np.ndarray, first: int, count: int, s: float
                 ) -> tuple[bool, float, float, float, float, float, float]:
    """The wrench of a table profile at ``s`` s after its start (linear in between); False
    (and zeros) outside the table."""
    if count < 2 or s < table[first, 0] or s > table[first + count - 1, 0]:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    j = first
    while j < first + count - 2 and table[j + 1, 0] < s:
        j += 1
    t0, t1 = table[j, 0], table[j + 1, 0]
    a = (s - t0) / (t1 - t0)
    r0, r1 = table[j], table[j + 1]
    return (True, (1.0 - a) * r0[1] + a * r1[1], (1.0 - a) * r0[2] + a * r1[2],
            (1.0 - a) * r0[3] + a * r1[3], (1.0 - a) * r0[4] + a * r1[4],
            (1.0 - a) * r0[5] + a * r1[5], (1.0 - a) * r0[6] + a * r1[6])


@njit(cache=True, _nrt=False, inline="always")
def scheduled_wrench(
    t: float, schedule: np.ndarray, table: np.ndarray, R: np.ndarray, out: np.ndarray,
    tip: np.ndarray,
) -> None:
    """``out = [f_ext world, tau_ext body]`` at the CoM of all scheduled wrenches at time ``t``,
    and ``tip = [f world, tau world]`` the part applied at the tool tip (what passes through
    the F/T sensor). ``R`` is the body->world rotation of the current state (the application
    points move with the body)."""
    out[:] = 0.0
    tip[:] = 0.0
    for k in range(schedule.shape[0]):
        kind = int(schedule[k, 0])
        if kind == NONE:
            continue
        if kind == TABLE:
            ok, fx, fy, fz, tx, ty, tz = _table_value(table, int(schedule[k, 2]),
                                                      int(schedule[k, 3]), t - schedule[k, 1])
            if not ok:
                continue
            a = 0.0
        else:
            a = profile_scale(kind, t, schedule[k, 1], schedule[k, 2])
            if a == 0.0:
                continue
            fx, fy, fz = a * schedule[k, 3], a * schedule[k, 4], a * schedule[k, 5]
            tx, ty, tz = a * schedule[k, 6], a * schedule[k, 7], a * schedule[k, 8]
        add_point_wrench((fx, fy, fz), (tx, ty, tz), schedule[k, 9:12], R, out)
        bx, by, bz = a * schedule[k, 12], a * schedule[k, 13], a * schedule[k, 14]
        out[3] += bx
        out[4] += by
        out[5] += bz
        if schedule[k, 15] != 0.0:
            tip[0] += fx
            tip[1] += fy
            tip[2] += fz
            tip[3] += tx + R[0, 0] * bx + R[0, 1] * by + R[0, 2] * bz
            tip[4] += ty + R[1, 0] * bx + R[1, 1] * by + R[1, 2] * bz
            tip[5] += tz + R[2, 0] * bx + R[2, 1] * by + R[2, 2] * bz


def encode_schedule(
    profiles: Sequence[WrenchProfileConfig], tool: ToolConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Validated profiles -> ``(schedule (S, 16), table (W, 7))`` for the compiled loop."""
    rows = []
    tables = [np.zeros((0, 7))]
    n_tab = 0
    for p in profiles:
        # ``point`` is a name or a body-frame vector: compare names only when it is a string
        # (an array compared with a string gives an elementwise, ambiguous truth value)
        via_tool = isinstance(p.point, str) and p.point == "tool_tip"
        if isinstance(p.point, str):
            r = tool.tip_body_m if via_tool else np.zeros(3)
        else:
            r = np.asarray(p.point, dtype=float)
        row = np.zeros(SCHEDULE_WIDTH)
        row[0] = _KINDS[p.profile]
        row[1] = p.start_s
        row[2] = p.duration_s
        row[3:6] = p.force_world_N
        row[6:9] = p.torque_world_Nm
        row[9:12] = r
        row[12:15] = p.torque_body_Nm
        row[15] = 1.0 if via_tool else 0.0
        if p.profile == "table":
            tab = np.asarray(p.table, dtype=float)
            row[2], row[3] = n_tab, len(tab)
            row[4:9] = 0.0
            row[12:15] = 0.0
            tables.append(tab)
            n_tab += len(tab)
        rows.append(row)
    schedule = np.array(rows, dtype=np.float64).reshape(-1, SCHEDULE_WIDTH)
    return schedule, np.ascontiguousarray(np.vstack(tables), dtype=np.float64)


class Schedule(NamedTuple):
    """The scheduled wrenches of a run (one vehicle; a batch has a leading vehicle axis and
    zero rows, kind ``NONE``, as padding)."""

    rows: np.ndarray  # (S, SCHEDULE_WIDTH)
    table: np.ndarray  # (W, 7)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Schedule:
        """The scenario's scheduled wrenches on ``cfg.vehicle.tool``."""
        return schedule_record(scenario.wrenches, cfg.vehicle.tool)


def schedule_record(profiles: Sequence[WrenchProfileConfig], tool: ToolConfig) -> Schedule:
    return Schedule(*encode_schedule(profiles, tool))

