"""F/T sensor faults (injected), the sensor's health monitor and the fallback of the
controller's wrench to the Lyapunov wrench observer.

Injection (:func:`ft_inject`, per raw sample, before the pipeline): ``stuck`` repeats the
last sample delivered before the fault; ``nan`` makes the sample NaN; ``dropout`` delivers no
sample (the pipeline keeps its last state); ``saturation`` clips forces and torques at the
given levels and flags the sample saturated; ``bias_jump`` adds a constant offset.

Monitor (:func:`ft_health_sample` per sample, :func:`ft_fallback_step` per control step): the
sensor is unhealthy after ``bad_samples`` non-finite or saturated samples in a row,
``stuck_samples`` bit-identical samples in a row (a live sensor always has noise), no sample
for ``timeout_s``, or a force disagreement with the wrench observer above ``disagreement_N``
for ``disagreement_s`` (analytical redundancy: what catches a bias jump); healthy again once
none of these has held for ``recover_s``. While unhealthy the controller uses the observer's
wrench instead of the F/T pipeline's, and every transition is counted and logged.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "FTF_WIDTH",
    "FTH_WIDTH",
    "FT_FAULT_KINDS",
    "H_FALLBACK",
    "H_FAULT",
    "H_HEALTHY",
    "H_LAST",
    "H_OK",
    "H_TRANS",
    "FtFaultKind",
    "FtHealth",
    "ft_fallback_step",
    "ft_health_record",
    "ft_health_sample",
    "ft_inject",
]


class FtFaultKind(IntEnum):
    """Kinds of injected F/T sensor fault (``sensing.ft_faults[].kind``, by its lower-case
    name; the kernels compare plain ints, the ``K_*`` constants)."""

    STUCK = 1
    NAN = 2
    DROPOUT = 3
    SATURATION = 4
    BIAS_JUMP = 5


FT_FAULT_KINDS = {k.name.lower(): int(k) for k in FtFaultKind}
K_STUCK, K_NAN, K_DROPOUT, K_SAT, K_BIAS = (int(k) for k in FtFaultKind)
FTF_WIDTH = 11
"""Fault row: ``[kind, t0, t1, level_N, level_Nm, bias (6)]``."""

# monitor state: streaks, last raw sample (6), sample age, disagreement time, healthy flag,
# time since the last problem, fallback flag, transitions, active fault kind, held sample (6)
(H_BAD, H_STUCK, H_LAST, H_AGE, H_DIS, H_HEALTHY, H_OK, H_FALLBACK, H_TRANS, H_FAULT,
 H_HELD) = (0, 1, 2, 8, 9, 10, 11, 12, 13, 14, 15)
FTH_WIDTH = 21


class FtHealth(NamedTuple):
    """Injected F/T faults and the monitor's settings (one vehicle; a batch has a leading
    vehicle axis)."""

    faults: np.ndarray  # (F, FTF_WIDTH)
    n_faults: int       # int
    enabled: int        # int: the fallback is on
    bad_n: int          # int
    stuck_n: int        # int
    timeout: float      # s
    dis_N: float        # N
    dis_s: float        # s
    recover_s: float    # s

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> FtHealth:
        """The record of ``cfg.sensing``'s F/T faults and health monitor."""
        return ft_health_record(cfg.sensing)


def ft_health_record(sensing: Any) -> FtHealth:
    """The record of ``sensing.ft_faults`` and ``sensing.ft_fallback``."""
    fb = sensing.ft_fallback
    rows = np.zeros((max(1, len(sensing.ft_faults)), FTF_WIDTH))
    for k, f in enumerate(sensing.ft_faults):
        rows[k, 0:5] = (FT_FAULT_KINDS[f.kind], f.start_s, f.start_s + f.duration_s,
                        f.level_N, f.level_Nm)
        rows[k, 5:11] = np.asarray(f.bias, dtype=float)
    # a sensor model without noise repeats its samples in steady flight: no stuck test then
    noisy = bool(np.any(np.asarray(sensing.ft_sensor.noise_std) > 0.0))
    return FtHealth(rows, len(sensing.ft_faults), int(fb.enabled), int(fb.bad_samples),
                    int(fb.stuck_samples) if noisy else 2 ** 62, float(fb.timeout_s),
                    float(fb.disagreement_N),
                    float(fb.disagreement_s), float(fb.recover_s))



@njit(cache=True, _nrt=False)
def ft_inject(h: FtHealth, t: float, raw: np.ndarray, st: np.ndarray) -> tuple[bool, bool]:
    """Apply the faults active at ``t`` to the raw sample ``raw`` (sensor frame, in place);
    returns ``(delivered, saturated)``. ``st``: the monitor state (FTH_WIDTH,)."""
    delivered, saturated, stuck = True, False, False
    st[H_FAULT] = 0.0
    for k in range(h.n_faults):
        f = h.faults[k]
        if not f[1] <= t < f[2]:
            continue
        kind = int(f[0])
        st[H_FAULT] = kind
        if kind == K_STUCK:
            stuck = True
        elif kind == K_NAN:
            for j in range(6):
                raw[j] = math.nan
        elif kind == K_DROPOUT:
            delivered = False
        elif kind == K_SAT:
            for j in range(6):
                lim = f[3] if j < 3 else f[4]
                if raw[j] > lim:
                    raw[j] = lim
                    saturated = True
                elif raw[j] < -lim:
                    raw[j] = -lim
                    saturated = True
        elif kind == K_BIAS:
            for j in range(6):
                raw[j] += f[5 + j]
    if stuck:
        for j in range(6):
            raw[j] = st[H_HELD + j]
    elif delivered:
        for j in range(6):
            st[H_HELD + j] = raw[j]
    return delivered, saturated


@njit(cache=True, _nrt=False)
def ft_health_sample(h: FtHealth, st: np.ndarray, raw: np.ndarray, saturated: bool,
                     delivered: bool, dt: float) -> None:
    """Update the streaks after one sample period of the sensor (``dt`` s)."""
    if not delivered:
        st[H_AGE] += dt
        return
    st[H_AGE] = 0.0
    bad = saturated
    same = True
    for j in range(6):
        if not math.isfinite(raw[j]):
            bad = True
        if raw[j] != st[H_LAST + j]:
            same = False
        st[H_LAST + j] = raw[j]
    st[H_BAD] = st[H_BAD] + 1.0 if bad else 0.0
    st[H_STUCK] = st[H_STUCK] + 1.0 if same and not bad else 0.0


@njit(cache=True, _nrt=False)
def ft_fallback_step(h: FtHealth, st: np.ndarray, f_ft: np.ndarray, f_obs: np.ndarray,
                     t_now: float, dt: float) -> bool:
    """One control step of the monitor: the disagreement timer (forces of the F/T pipeline
    and the observer, world), the healthy flag with its recovery time; returns True when the
    controller must use the observer. Counts transitions in ``st[H_TRANS]``."""
    d2 = 0.0
    for j in range(3):
        d2 += (f_ft[j] - f_obs[j]) ** 2
    st[H_DIS] = st[H_DIS] + dt if d2 > h.dis_N * h.dis_N else 0.0
    problem = (st[H_BAD] >= h.bad_n or st[H_STUCK] >= h.stuck_n or st[H_AGE] > h.timeout
               or st[H_DIS] >= h.dis_s)
    if problem:
        st[H_OK] = 0.0
        st[H_HEALTHY] = 0.0
    else:
        st[H_OK] += dt
        if st[H_OK] >= h.recover_s:
            st[H_HEALTHY] = 1.0
    fallback = h.enabled != 0 and st[H_HEALTHY] == 0.0
    if (st[H_FALLBACK] != 0.0) != fallback:
        st[H_TRANS] += 1.0
    st[H_FALLBACK] = 1.0 if fallback else 0.0
    return fallback
