"""Build the compiled loop's inputs from validated configs and run it (single or batched).

>>> from aphi import load_config
>>> from aphi.sim import Scenario, simulate
>>> cfg = load_config("paper")
>>> log = simulate(cfg, Scenario.hover(cfg, duration_s=2.0))          # doctest: +SKIP
>>> log["eta"][:, 1]                                                   # pitch (rad)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig, WrenchProfileConfig
from aphi.sim.disturbances import SCHEDULE_WIDTH, encode_schedule
from aphi.sim.log import SimLog
from aphi.sim.loop import LOG_WIDTH, advance
from aphi.sim.params import NXS, SimParams, SimState
from aphi.sim.reference import hover_reference

__all__ = ["Scenario", "SimulationError", "build_params", "initial_state", "simulate",
           "simulate_batch"]

ProgressFn = Callable[[float], None]


class SimulationError(RuntimeError):
    """A run stopped early (singular attitude or non-finite numbers); the partial log is kept
    in ``.log``."""

    def __init__(self, message: str, log: SimLog | None = None) -> None:
        super().__init__(message)
        self.log = log


@dataclass
class Scenario:
    """What a run does: a reference, scheduled wrenches, a duration and an initial state."""

    reference: np.ndarray
    """Waypoints ``(n, 4)``: ``[t_s, x, y, z]`` world NED (m)."""
    duration_s: float
    wrenches: Sequence[WrenchProfileConfig] = field(default_factory=list)
    x0: np.ndarray | None = None
    """Initial plant state (12,); default: at rest at the first waypoint, level, yaw psi*."""

    @classmethod
    def hover(
        cls, cfg: AphiConfig, duration_s: float, position_world_m: np.ndarray | None = None,
        wrenches: Sequence[WrenchProfileConfig] = (),
    ) -> Scenario:
        pos = (cfg.experiments.hover_push.hover_position_world_m
               if position_world_m is None else position_world_m)
        return cls(hover_reference(pos), duration_s, list(wrenches))

    def __post_init__(self) -> None:
        ref = np.asarray(self.reference, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != 4 or ref.shape[0] < 1:
            raise ValueError("Scenario.reference must have shape (n, 4): [t_s, x, y, z]")
        if not np.all(np.isfinite(ref)):
            raise ValueError("Scenario.reference contains a non-finite number")
        if np.any(np.diff(ref[:, 0]) <= 0):
            raise ValueError("Scenario.reference times must be strictly increasing")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"Scenario.duration_s must be > 0, got {self.duration_s}")
        self.reference = ref
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=float)
            if x0.shape != (12,) or not np.all(np.isfinite(x0)):
                raise ValueError("Scenario.x0 must be 12 finite numbers [p, v, eta, omega]")
            self.x0 = x0


def initial_state(cfg: AphiConfig, scenario: Scenario) -> np.ndarray:
    """Plant state at t = 0 (12,)."""
    if scenario.x0 is not None:
        return np.asarray(scenario.x0, dtype=float)
    x0 = np.zeros(12)
    x0[:3] = scenario.reference[0, 1:4]
    x0[8] = cfg.tracker.psi_star_rad
    return x0


def n_steps(cfg: AphiConfig, scenario: Scenario) -> int:
    return round(scenario.duration_s * cfg.rates.control_hz) + 1


def _stack(values: Sequence[Any], dtype: type = np.float64) -> np.ndarray:
    return np.ascontiguousarray(np.stack([np.asarray(v, dtype=dtype) for v in values]))


def _pad(arrays: list[np.ndarray], width: int) -> np.ndarray:
    rows = max(1, max(a.shape[0] for a in arrays))
    out = np.zeros((len(arrays), rows, width))
    for i, a in enumerate(arrays):
        out[i, : a.shape[0]] = a
    return out


def build_params(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario]) -> SimParams:
    """Batched :class:`SimParams` for vehicles ``cfgs[i]`` running ``scenarios[i]``."""
    if len(cfgs) != len(scenarios) or not cfgs:
        raise ValueError("build_params needs one scenario per config (at least one)")
    J = [np.asarray(c.vehicle.M_qr) for c in cfgs]
    N = [np.asarray(c.idapbc.N) for c in cfgs]
    sched, tabs = zip(*(encode_schedule(s.wrenches, c.vehicle.tool)
                        for c, s in zip(cfgs, scenarios, strict=True)), strict=True)
    return SimParams(
        m=_stack([c.vehicle.m for c in cfgs]),
        g=_stack([c.vehicle.g for c in cfgs]),
        J=_stack(J),
        J_inv=_stack([np.linalg.inv(j) for j in J]),
        c_m=_stack([c.vehicle.m for c in cfgs]),
        c_J=_stack(J),
        c_J_inv=_stack([np.linalg.inv(j) for j in J]),
        m_d=_stack([c.idapbc.m_d for c in cfgs]),
        N=_stack(N),
        N_inv=_stack([np.linalg.inv(n) for n in N]),
        K_p=_stack([c.idapbc.K_p for c in cfgs]),
        K_bar_R=_stack([c.idapbc.K_bar_R for c in cfgs]),
        K_R=_stack([c.idapbc.K_R for c in cfgs]),
        k_d=_stack([c.idapbc.k_d for c in cfgs]),
        k_T=_stack([c.idapbc.k_T(c.vehicle.m) for c in cfgs]),
        k_bar_T=_stack([c.idapbc.k_bar_T for c in cfgs]),
        trk_K_p=_stack([c.tracker.K_p_pos for c in cfgs]),
        trk_K_d=_stack([c.tracker.K_d_pos for c in cfgs]),
        trk_s_max=_stack([math.sin(c.tracker.tilt_limit_rad) for c in cfgs]),
        trk_psi=_stack([c.tracker.psi_star_rad for c in cfgs]),
        dt_control=_stack([1.0 / c.rates.control_hz for c in cfgs]),
        n_sub=_stack([c.rates.substeps for c in cfgs], np.int64),
        reference=_pad([s.reference for s in scenarios], 4),
        n_reference=_stack([s.reference.shape[0] for s in scenarios], np.int64),
        schedule=_pad(list(sched), SCHEDULE_WIDTH),
        wrench_table=_pad(list(tabs), 7),
    )


def build_state(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario]) -> SimState:
    n = len(cfgs)
    x = np.zeros((n, NXS))
    for i, (c, s) in enumerate(zip(cfgs, scenarios, strict=True)):
        x[i, :12] = initial_state(c, s)
    return SimState(
        x=x, u=np.zeros((n, 4)), comps=np.zeros((n, 5, 4)), eta_star=np.zeros((n, 3)),
        u_o=np.zeros((n, 4)), w_ref=np.zeros(n), k=np.zeros(n, np.int64),
        status=np.zeros(n, np.int64),
    )


_STATUS_TEXT = {1: "attitude reached the Euler singularity (|cos theta| < 1e-3)",
                2: "a non-finite number appeared (input or state); the input was not applied"}


def simulate_batch(
    cfgs: Sequence[AphiConfig],
    scenarios: Sequence[Scenario],
    progress: ProgressFn | None = None,
    chunk_s: float = 0.5,
    raise_on_failure: bool = True,
) -> list[SimLog]:
    """Run vehicles side by side in the compiled loop; returns one :class:`SimLog` each.

    The loop runs in chunks of ``chunk_s`` simulated seconds so that ``progress(fraction)`` can
    be reported; chunking does not change the result (the loop state carries over exactly).
    """
    P = build_params(cfgs, scenarios)
    S = build_state(cfgs, scenarios)
    steps = [n_steps(c, s) for c, s in zip(cfgs, scenarios, strict=True)]
    k_total = max(steps)
    log = np.full((len(cfgs), k_total, LOG_WIDTH), np.nan)
    chunk = max(1, round(chunk_s * min(c.rates.control_hz for c in cfgs)))
    k = 0
    while k < k_total:
        k = min(k + chunk, k_total)
        advance(P, S, k, log)
        if progress is not None:
            progress(k / k_total)
    out = []
    for i, (cfg, n) in enumerate(zip(cfgs, steps, strict=True)):
        status = int(S.status[i])
        rows = int(min(S.k[i], n))
        lg = SimLog(log[i, :rows].copy(), status=_STATUS_TEXT.get(status, "ok"))
        if status and raise_on_failure:
            raise SimulationError(f"run stopped at t = {rows / cfg.rates.control_hz:.3f} s: "
                                  f"{_STATUS_TEXT[status]}", lg)
        out.append(lg)
    return out


def simulate(
    cfg: AphiConfig, scenario: Scenario, progress: ProgressFn | None = None,
    chunk_s: float = 0.5,
) -> SimLog:
    """Run one vehicle (a batch of one)."""
    return simulate_batch([cfg], [scenario], progress=progress, chunk_s=chunk_s)[0]
