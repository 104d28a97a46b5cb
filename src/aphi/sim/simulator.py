"""Run the compiled loop, single or batched, on inputs built from validated configs
(:mod:`aphi.sim.build`) for a :class:`~aphi.sim.scenario.Scenario`.

```python
from aphi import load_config
from aphi.sim import Scenario, simulate
cfg = load_config("paper")
log = simulate(cfg, Scenario.hover(cfg, duration_s=2.0))
log["eta"][:, 1]                                                   # pitch (rad)
```
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

import numpy as np

from aphi.config.models import AphiConfig
from aphi.sensing.ukf import MEAS_WIDTH, UKF_NE, UKF_NX
from aphi.sim.build import (
    build_params,
    build_state,
    delay_lines,
    hover_rotor_speed,
    initial_estimate,
    mocap_latency_steps,
)
from aphi.sim.log import SimLog
from aphi.sim.loop import LOG_WIDTH, advance, threads
from aphi.sim.scenario import Scenario, initial_state, n_steps

__all__ = [
    "STATUS_TEXT",
    "Scenario",
    "SimulationError",
    "build_params",
    "build_state",
    "check_run_size",
    "delay_lines",
    "hover_rotor_speed",
    "initial_estimate",
    "initial_state",
    "mocap_latency_steps",
    "simulate",
    "simulate_batch",
    "simulate_batches",
    "simulate_reduced",
]


ProgressFn = Callable[[float], None]
T = TypeVar("T")


class SimulationError(RuntimeError):
    """A run stopped early (singular attitude or non-finite numbers); the partial log is kept
    in ``.log``."""

    def __init__(self, message: str, log: SimLog | None = None) -> None:
        super().__init__(message)
        self.log = log


def _free_memory_bytes() -> int:
    """Free physical memory (bytes), or the total if the system does not say."""
    try:
        pages = os.sysconf("SC_AVPHYS_PAGES")
        size = os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 << 30
    return int(pages) * int(size)


def check_applicable(cfg: AphiConfig, scenario: Scenario) -> None:
    """ValueError naming the entry when a configured fault cannot act in this run: it starts
    at or after the end, it is shorter than the period of what it acts on (it may touch no
    sample), or (F/T faults) the F/T sensor does not run in this flight. A fault the run cannot
    apply would otherwise be "survived" without having happened."""
    end = scenario.duration_s
    ft = cfg.sensing.ft_sensor
    if cfg.sensing.ft_faults and not (cfg.sensing.wrench_source == "ft_sensor"
                                      or scenario.sensing == "all"):
        raise ValueError(f"sensing.ft_faults: the F/T sensor does not run in this flight "
                         f"(sensing.wrench_source = {cfg.sensing.wrench_source!r}), so its "
                         "faults cannot be applied; set sensing.wrench_source = 'ft_sensor' "
                         "or drop the faults")
    groups: list[tuple[str, Sequence[Any], float, str]] = [
        ("sensing.ft_faults", cfg.sensing.ft_faults, 1.0 / ft.rate_hz, "F/T sample"),
        ("vehicle.rotors.faults", cfg.vehicle.rotors.faults, 1.0 / cfg.rates.physics_hz,
         "physics step")]
    for where, faults, period, what in groups:
        for i, f in enumerate(faults):
            if f.start_s >= end:
                raise ValueError(f"{where}.{i}.start_s ({f.start_s:g} s) is at or after the end "
                                 f"of the run ({end:g} s): the fault would never act")
            if f.duration_s < period:
                raise ValueError(f"{where}.{i}.duration_s ({f.duration_s:g} s) is shorter than "
                                 f"one {what} ({period:g} s): the fault may touch no sample")
    period = 1.0 / cfg.sensing.mocap.rate_hz
    for i, (t0, t1) in enumerate(cfg.sensing.mocap.dropout_windows_s):
        if cfg.sensing.state_source != "estimated":
            raise ValueError("sensing.mocap.dropout_windows_s: motion capture is used only "
                             "with sensing.state_source = 'estimated'; the dropouts cannot be "
                             "applied")
        if t0 >= end:
            raise ValueError(f"sensing.mocap.dropout_windows_s.{i} starts at {t0:g} s, at or "
                             f"after the end of the run ({end:g} s)")
        if t1 - t0 < period:
            raise ValueError(f"sensing.mocap.dropout_windows_s.{i} lasts {t1 - t0:g} s, "
                             f"shorter than one motion-capture period ({period:g} s)")


def check_run_size(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario]) -> int:
    """The bytes a batch of these runs allocates: its log and its delay lines (the state
    estimator's buffer of the motion-capture latency, the telemetry's delay); ValueError
    naming the cause when they would not fit in half of the free memory, or when a
    configured fault cannot act in its run (:func:`check_applicable`); checked before
    anything is allocated or run."""
    for c, sc in zip(cfgs, scenarios, strict=True):
        check_applicable(c, sc)
    steps = [n_steps(c, s) for c, s in zip(cfgs, scenarios, strict=True)]
    rows = max((n - 1) // max(1, int(s.log_every)) + 1
               for n, s in zip(steps, scenarios, strict=True))
    log_bytes = len(cfgs) * rows * LOG_WIDTH * 8
    B, L = delay_lines(cfgs)
    line_bytes = len(cfgs) * 8 * (B * (UKF_NX + UKF_NE * UKF_NE + 6 + MEAS_WIDTH) + L * 8)
    need = log_bytes + line_bytes
    free = _free_memory_bytes()
    if need > free // 2:
        if line_bytes > log_bytes:
            raise ValueError(
                f"the delay lines of this run would take {line_bytes / 2**30:.3g} GiB "
                f"({len(cfgs)} vehicle(s); motion-capture latency {B - 2} control steps, "
                f"telemetry delay {L - 1}), more than half of the {free / 2**30:.3g} GiB of "
                "free memory; lower sensing.mocap.latency_s or "
                "vehicle.rotors.telemetry.delay_s")
        longest = max(s.duration_s for s in scenarios)
        raise ValueError(
            f"the log of this run would take {log_bytes / 2**30:.3g} GiB ({len(cfgs)} "
            f"vehicle(s) x {rows} logged steps x {LOG_WIDTH} numbers x 8 bytes), more than "
            f"half of the {free / 2**30:.3g} GiB of free memory; shorten the run (longest "
            f"duration {longest:g} s) or log fewer steps (log_every)")
    return need


STATUS_TEXT = {1: "attitude reached the Euler singularity (|cos theta| < 1e-3)",
                2: "a non-finite number appeared (input or state); the input was not applied",
                3: "the state estimator failed (covariance not positive definite or a "
                   "non-finite estimate); the input was not applied"}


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

    Parameters
    ----------
    cfgs : sequence of AphiConfig
        One configuration per vehicle.
    scenarios : sequence of Scenario
        One scenario per vehicle (the same length as ``cfgs``).
    progress : callable or None
        ``progress(fraction)``, called between chunks; None: silent.
    chunk_s : float
        Simulated seconds between progress reports (does not change the result).
    raise_on_failure : bool
        Raise :class:`SimulationError` when a vehicle fails (diverges); False: its log stops
        there and carries the status.
    """
    check_run_size(cfgs, scenarios)
    return _run_checked(cfgs, scenarios, progress, chunk_s, raise_on_failure)


def _run_checked(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario],
                 progress: ProgressFn | None, chunk_s: float,
                 raise_on_failure: bool) -> list[SimLog]:
    """:func:`simulate_batch` of a batch already through :func:`check_run_size`: a fresh
    log (NaN-filled) and the loop."""
    log = np.full((len(cfgs), _log_rows(cfgs, scenarios), LOG_WIDTH), np.nan)
    return _simulate_into(cfgs, scenarios, log, progress, chunk_s, raise_on_failure)


def _vehicle_log_rows(cfg: AphiConfig, scenario: Scenario) -> int:
    """Rows of one vehicle's log (a ``log_every`` below 1 counts as 1 here: the run's
    checks refuse it with their own message)."""
    return (n_steps(cfg, scenario) - 1) // max(1, int(scenario.log_every)) + 1


def _log_rows(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario]) -> int:
    """Rows of a batch's log: the longest of its vehicles' logs."""
    return max(_vehicle_log_rows(c, s) for c, s in zip(cfgs, scenarios, strict=True))


def _simulate_into(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario], log: np.ndarray,
                   progress: ProgressFn | None, chunk_s: float, raise_on_failure: bool
                   ) -> list[SimLog]:
    """:func:`simulate_batch` into ``log`` ((vehicles, rows, LOG_WIDTH), NaN, C-contiguous);
    the logs returned are views of it."""
    P = build_params(cfgs, scenarios)
    S = build_state(cfgs, scenarios, P)
    steps = [n_steps(c, s) for c, s in zip(cfgs, scenarios, strict=True)]
    k_total = max(steps)
    every = [int(s.log_every) for s in scenarios]
    chunk = max(1, round(chunk_s * min(c.rates.control_hz for c in cfgs)))
    k = 0
    while k < k_total:
        k = min(k + chunk, k_total)
        advance(P, S, k, log)
        if progress is not None:
            progress(k / k_total)
    out = []
    for i, (cfg, n, e) in enumerate(zip(cfgs, steps, every, strict=True)):
        # a vehicle of a batch runs on to the batch's longest run: what happens to it after
        # its own last step (k >= n) is no part of its run, so its result does not depend on
        # the batch it ran in
        status = int(S.status[i]) if int(S.k[i]) < n else 0
        done = int(min(S.k[i], n))
        rows = (done - 1) // e + 1 if done else 0
        # a view (each vehicle's rows are contiguous): no second copy of the batch's logs
        lg = SimLog(log[i, :rows], status=STATUS_TEXT.get(status, "ok"))
        if status and raise_on_failure:
            raise SimulationError(f"run stopped at t = {done / cfg.rates.control_hz:.3f} s: "
                                  f"{STATUS_TEXT[status]}", lg)
        out.append(lg)
    return out


LOG_BUDGET_BYTES = 48 << 20
"""Log memory one group of :func:`simulate_batches` may take (bytes)."""


def simulate_batches(
    cfgs: Sequence[AphiConfig],
    scenarios: Sequence[Scenario],
    raise_on_failure: bool = False,
    log_budget_bytes: int = LOG_BUDGET_BYTES,
) -> Iterator[SimLog]:
    """The logs of :func:`simulate_batch`, one per vehicle in order, from consecutive groups
    of vehicles whose logs take at most ``log_budget_bytes`` together (and at least as many
    vehicles as threads, or one): a scan that reduces each log to a few numbers holds one
    group's logs at a time instead of all of them. The results are those of one batch (the
    vehicles are independent).

    Parameters
    ----------
    cfgs : sequence of AphiConfig
        One configuration per vehicle.
    scenarios : sequence of Scenario
        One scenario per vehicle.
    raise_on_failure : bool
        As in :func:`simulate_batch`.
    log_budget_bytes : int
        The most memory the logs of one group may take (bytes)."""
    for start, stop in _groups(cfgs, scenarios, log_budget_bytes):
        logs = _run_checked(cfgs[start:stop], scenarios[start:stop], None, 0.5,
                            raise_on_failure)
        while len(logs) > 1:
            yield logs.pop(0)
        # the group's last log as a copy: the group's array goes as soon as the caller
        # drops the earlier logs, not when it drops this one (after the next group is built)
        yield logs.pop().copy()


def _groups(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario],
            log_budget_bytes: int) -> list[tuple[int, int]]:
    """``[(start, stop)]``: consecutive groups of vehicles whose logs take at most
    ``log_budget_bytes`` together (at least as many vehicles as threads, or one), a whole
    number of vehicles per thread where the group is cut short; every group checked with
    :func:`check_run_size` (what is allocated at once) before any runs."""
    per = [_vehicle_log_rows(c, s) * LOG_WIDTH * 8 for c, s in zip(cfgs, scenarios,
                                                                    strict=True)]
    least = threads()
    out, start = [], 0
    while start < len(cfgs):
        stop, used = start, 0
        while stop < len(cfgs) and (stop - start < least or used + per[stop]
                                    <= log_budget_bytes):
            used += per[stop]
            stop += 1
        if stop < len(cfgs) and stop - start > least:
            # a whole number of vehicles per thread (3 on 2 threads take as long as 4)
            stop = start + (stop - start) // least * least
        out.append((start, stop))
        start = stop
    for a, b in out:
        check_run_size(cfgs[a:b], scenarios[a:b])
    return out


def simulate_reduced(
    cfgs: Sequence[AphiConfig],
    scenarios: Sequence[Scenario],
    reduce: Callable[[int, SimLog], T],
    log_budget_bytes: int = LOG_BUDGET_BYTES,
) -> list[T]:
    """``[reduce(i, log_i)]`` of the vehicles' logs, in order, run in the groups of
    :func:`simulate_batches` (the same logs) through one reused log buffer: a scan that
    reduces each log to a few numbers as it comes does not map fresh memory for every group
    (on this project's 2-core machine a fresh log's pages made a group of the design tool's
    runs 14 % to 76 % slower, measured against one reused buffer in one process). A failed
    vehicle's log stops where it failed and carries its status
    (``raise_on_failure=False``).

    Parameters
    ----------
    cfgs : sequence of AphiConfig
        One configuration per vehicle.
    scenarios : sequence of Scenario
        One scenario per vehicle.
    reduce : callable
        ``reduce(i, log)`` of vehicle ``i``'s log; the log is a view of the shared buffer,
        valid only during the call (copy what is kept).
    log_budget_bytes : int
        The most memory the logs of one group may take (bytes)."""
    groups = _groups(cfgs, scenarios, log_budget_bytes)
    shapes = [(b - a, _log_rows(cfgs[a:b], scenarios[a:b])) for a, b in groups]
    buf = np.empty(max((n * r for n, r in shapes), default=0) * LOG_WIDTH)
    out: list[T] = []
    for (a, b), (n, r) in zip(groups, shapes, strict=True):
        log = buf[:n * r * LOG_WIDTH].reshape(n, r, LOG_WIDTH)
        log.fill(np.nan)
        logs = _simulate_into(cfgs[a:b], scenarios[a:b], log, None, 0.5, False)
        out += [reduce(a + j, lg) for j, lg in enumerate(logs)]
    return out


def simulate(
    cfg: AphiConfig, scenario: Scenario, progress: ProgressFn | None = None,
    chunk_s: float = 0.5,
) -> SimLog:
    """Run one vehicle (a batch of one).

    Parameters
    ----------
    cfg : AphiConfig
        The vehicle's configuration.
    scenario : Scenario
        What it does.
    progress : callable or None
        ``progress(fraction)``, called between chunks; None: silent.
    chunk_s : float
        Simulated seconds between progress reports (does not change the result).
    """
    return simulate_batch([cfg], [scenario], progress=progress, chunk_s=chunk_s)[0]
