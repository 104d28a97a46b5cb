"""A population of candidates on the design's scenarios: one batch of the compiled loop, each
run reduced to its metrics, then per candidate the risk measure of each objective over the
scenarios, its bootstrap confidence interval and the constraints' values.

Risk measures over the ``n`` scenarios' values ``x`` (lower is better):

* ``mean``: the mean;
* ``worst_decile``: the 0.9 quantile (linear interpolation): at most a tenth of the
  scenarios do worse;
* ``cvar10``: the mean of the worst ``ceil(n / 10)`` values (the conditional value at risk
  at 90 %).

Each run's metrics are its task's (:mod:`aphi.design.tasks`). A run that stopped early
counts as diverged (and so, on the ceiling, does one whose tool never touched); both count
toward ``constraints.max_diverged_fraction``.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.design.spec import (
    DesignSpec,
    candidate_config,
    in_scenario,
    nominal_config,
    scenario_draws,
)

__all__ = ["Evaluation", "LocalProcesses", "config_hash", "evaluate", "risk", "satisfied",
           "stability_constraint"]

GROUP = 64
"""Runs in one task of a Dask cluster or of :class:`LocalProcesses` (a task builds, runs and
reduces them); in one process the built-in loop takes a generation's runs in one call, in
groups under its log budget, and MuJoCo's runs go to one pool of worker processes."""

PENALTY = 1e9
"""An objective's value for a candidate none of whose scenarios ran to the end."""


def risk(values: np.ndarray, measure: str) -> Any:
    """The risk measure ``measure`` (``mean``, ``worst_decile``, ``cvar10``) of ``values``
    (over its last axis: one value per scenario, lower is better).

    Parameters
    ----------
    values : ndarray
        One value per scenario (or rows of them: one measure per row).
    measure : str
        See the module docstring.
    """
    x = np.asarray(values, dtype=float)
    if x.shape[-1] == 0:
        return PENALTY
    if measure == "mean":
        r = x.mean(axis=-1)
    elif measure == "worst_decile":
        r = np.quantile(x, 0.9, axis=-1)
    elif measure == "cvar10":
        k = max(1, math.ceil(x.shape[-1] / 10))
        r = np.sort(x, axis=-1)[..., -k:].mean(axis=-1)
    else:
        raise ValueError(f"unknown risk measure {measure!r}")
    return float(r) if np.ndim(r) == 0 else r


def _interval(values: np.ndarray, measure: str, seed: int, n_boot: int = 1000
              ) -> tuple[float, float]:
    """95 % bootstrap interval (percentile) of the risk measure over the scenarios."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    boots = risk(x[rng.integers(0, x.size, (n_boot, x.size))], measure)
    lo, hi = np.quantile(boots, [0.025, 0.975])
    return (float(lo), float(hi))


def satisfied(constraints: dict[str, float]) -> bool:
    """Whether every constraint holds (each value at most 0).

    Parameters
    ----------
    constraints : dict
        Each constraint's value (name -> value).
    """
    return all(v <= 0.0 for v in constraints.values())


@dataclass
class Evaluation:
    """One candidate on the scenarios.

    Parameters
    ----------
    params : dict
        The candidate's variables (name -> value).
    objectives : dict
        The risk measure of each objective over the scenarios (diverged ones left out).
    intervals : dict
        Each objective's 95 % bootstrap interval of that measure.
    constraints : dict
        Each constraint's value: at most 0 when it holds.
    per_scenario : dict
        Each objective's value per scenario (None: diverged), and ``diverged`` (1 or 0).
    config_hash : str
        :func:`config_hash` of the candidate's nominal configuration.
    censored : dict
        The objectives of which some scenario gave only a bound (a response that had not
        settled by the end of the run): a comparison of them tests nothing.
    """

    params: dict[str, float]
    objectives: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    constraints: dict[str, float]
    per_scenario: dict[str, list[float | None]] = field(default_factory=dict)
    config_hash: str = ""
    censored: dict[str, bool] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return satisfied(self.constraints)


def config_hash(cfg: AphiConfig) -> str:
    """SHA-256 (16 hex digits) of the configuration's JSON."""
    return hashlib.sha256(cfg.model_dump_json().encode()).hexdigest()[:16]


def _mujoco_metrics(task: str, cfg: AphiConfig) -> dict[str, float | None]:
    """One run of ``cfg`` in MuJoCo reduced to the metrics of ``task`` (a worker process's
    task)."""
    from aphi.config.explicit import set_path
    from aphi.design.tasks import TASKS
    from aphi.sim.log import SimLog
    from aphi.sim.mujoco_backend import simulate_mujoco
    from aphi.sim.simulator import SimulationError

    t = TASKS[task]
    mj = cfg.model_copy(deep=True)
    set_path(mj, "physics", "mujoco")
    log: SimLog | None
    try:
        log = simulate_mujoco(mj, t.scenario(mj))
    except SimulationError as exc:
        log = exc.log
    return t.metrics(mj, log)


def _group_metrics(group: list[AphiConfig], engine: str, task: str = "ceiling"
                   ) -> list[dict[str, float | None]]:
    """The metrics of ``task`` of the runs ``group``: the built-in loop as one batch, or
    MuJoCo one run per worker process (as many as the loop's threads; MuJoCo's step runs one
    vehicle)."""
    from aphi.design.tasks import TASKS

    if engine == "builtin":
        from aphi.sim.simulator import simulate_reduced

        t = TASKS[task]
        return simulate_reduced(group, [t.scenario(c) for c in group],
                                lambda i, lg: t.metrics(group[i], lg))
    from aphi.sim.loop import threads

    n = min(threads(), len(group))
    if n <= 1:
        return [_mujoco_metrics(task, c) for c in group]
    pool = LocalProcesses(n)        # compiles the kernels first, once, not in every worker
    try:
        return _mujoco_on(pool, task, group)
    finally:
        pool.close()


def _mujoco_on(pool: LocalProcesses, task: str, runs: list[AphiConfig]
               ) -> list[dict[str, float | None]]:
    """The metrics of ``task`` of the MuJoCo runs ``runs``, one run per task of ``pool``, in
    order."""
    futures = [pool.submit(_mujoco_metrics, task, c) for c in runs]
    return [f.result() for f in futures]


def _one_loop_thread(parent: int) -> None:
    """A :class:`LocalProcesses` worker runs the compiled loop on one thread (a MuJoCo run
    has no loop threads), and ends itself within a second of its parent's end (a parent
    killed outright leaves the workers of a process pool waiting for work forever)."""
    import os
    import threading
    import time

    os.environ["NUMBA_NUM_THREADS"] = "1"

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="aphi-parent-watch", daemon=True).start()


class LocalProcesses:
    """The built-in loop's groups of runs on worker processes of this machine, one loop
    thread each, in the place of a Dask client (:func:`evaluate`'s ``client``): each process
    builds its runs' records, runs them and reduces their logs while the others run, so the
    Python work of a generation (records, metrics) is spread too, and no two threads step
    neighbouring vehicles of one batch (a generation of the ceiling example is shorter this
    way on this project's 2-core machine, measured in the changelog). The verification's
    MuJoCo runs go to the same workers. The results are those of one process (each run's
    result does not depend on its batch).

    Parameters
    ----------
    n : int
        Worker processes (the loop's :func:`~aphi.sim.loop.threads`).
    """

    def __init__(self, n: int) -> None:
        import multiprocessing as mp
        import os
        from concurrent.futures import ProcessPoolExecutor

        from aphi._warmup import ensure_compiled

        ensure_compiled()       # the kernels once, not in every worker at once
        self._pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                         initializer=_one_loop_thread,
                                         initargs=(os.getpid(),))

    def submit(self, fn: Any, *args: Any, pure: bool = False) -> Any:
        """``fn(*args)`` in a worker; a future (``pure``: Dask's, ignored)."""
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        """Stop the workers (the groups not started are dropped, the running ones waited
        for: each is bounded by its runs' length)."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def _run_config(spec: DesignSpec, nom: AphiConfig, recipe: tuple[Any, dict[str, Any]]
                ) -> AphiConfig:
    """One run's configuration from its recipe ``(base, draw)``: a candidate's variables
    (a dict) built from the nominal ``nom`` in the scenario ``draw``, or a configuration (a
    reference design) put into that scenario."""
    base, draw = recipe
    if isinstance(base, dict):
        return candidate_config(spec, base, draw, nom)
    run = base.model_copy(deep=True)
    in_scenario(spec, run, draw)
    return run


def _recipe_metrics(spec: DesignSpec, nom: AphiConfig,
                    recipes: list[tuple[Any, dict[str, Any]]], task: str
                    ) -> list[dict[str, float | None]]:
    """A worker's task: the runs of ``recipes`` (:func:`_run_config`) built and run in the
    built-in loop, reduced to the metrics of ``task``."""
    return _group_metrics([_run_config(spec, nom, r) for r in recipes], "builtin", task)


def evaluate(spec: DesignSpec, candidates: list[dict[str, float]], holdout: bool = False,
             configs: list[AphiConfig] | None = None, engine: str = "builtin",
             stability_stacks: tuple[str, ...] | None = None, client: Any = None
             ) -> list[Evaluation]:
    """Every candidate on every scenario of the spec (the search's, or the held-out ones),
    as one batch of the compiled loop (in groups that bound the logs' memory), or in MuJoCo.

    Parameters
    ----------
    spec : DesignSpec
        The design (objectives, risk measure, constraints, uncertainty).
    candidates : list of dict
        Each candidate's variables (name -> value); with ``configs``, a label per config.
    holdout : bool
        Use the held-out scenarios (never used in the search).
    configs : list of AphiConfig or None
        Evaluate these nominal configurations instead of the spec's candidates (the
        uncertainty and the seeds drawn the same way): a reference design such as the paper's.
    engine : str
        ``builtin`` (the compiled loop, the search's engine) or ``mujoco``.
    stability_stacks : tuple of str or None
        The stacks ``constraints.min_decay_rate_per_s`` is checked on (each candidate's
        nominal configuration, which is on ``spec.stack``, taken to each of them); None: the
        search's, :attr:`DesignSpec.stability_stacks`.
    client : dask.distributed.Client, LocalProcesses or None
        With the built-in engine, run the groups of runs as tasks of this Dask cluster or
        these local processes (each group one batch of the loop in a worker; the results are
        those of the same groups run here, in order); None: here.
    """
    stacks = spec.stability_stacks if stability_stacks is None else stability_stacks
    nom = nominal_config(spec)
    draws = scenario_draws(spec, holdout)
    nominal: list[AphiConfig] = []
    recipes: list[tuple[Any, dict[str, Any]]] = []
    for i, params in enumerate(candidates):
        if configs is None:
            nominal.append(candidate_config(spec, params, None, nom))
            recipes += [(params, d) for d in draws]
        else:
            nominal.append(configs[i])
            recipes += [(configs[i], d) for d in draws]
    metrics = []
    if client is not None and engine == "builtin":
        # each task builds its runs' configurations too (in the workers, not all here)
        futures = [client.submit(_recipe_metrics, spec, nom, recipes[a:a + GROUP], spec.task,
                                 pure=False) for a in range(0, len(recipes), GROUP)]
        for f in futures:                           # in order: the runs' order
            metrics += f.result()
    else:
        runs = [_run_config(spec, nom, r) for r in recipes]
        if engine == "mujoco" and isinstance(client, LocalProcesses):
            # one run per task on the local workers (no pool of its own to start)
            metrics = _mujoco_on(client, spec.task, runs)
        else:
            # one call: the built-in loop's groups under the log budget, through one reused
            # log buffer; MuJoCo's runs on one pool of worker processes, started once
            metrics = _group_metrics(runs, engine, spec.task)
    out = []
    n = len(draws)
    for i, params in enumerate(candidates):
        ms = metrics[i * n:(i + 1) * n]
        # the same bootstrap draws for every candidate: its intervals do not depend on the
        # batch it was evaluated in
        ev = _summarize(spec, params, nominal[i], ms, seed=spec.seed)
        if stacks and spec.constraints.min_decay_rate_per_s is not None:
            ev.constraints["decay_rate"] = stability_constraint(
                nominal[i], spec.stack, stacks, spec.constraints.min_decay_rate_per_s)
        out.append(ev)
    return out


def stability_constraint(cfg: AphiConfig, stack: str, stacks: tuple[str, ...],
                         limit: float) -> float:
    """``limit`` minus the slowest decay rate (1/s) of ``cfg``'s loop about hover over the
    stacks ``stacks`` (``cfg`` is on ``stack``; the realistic one is made from it with
    :func:`~aphi.config.stacks.with_stack`): at most 0 when the constraint holds; a loop
    whose hover is not reached counts as :data:`PENALTY`.

    Parameters
    ----------
    cfg : AphiConfig
        A candidate's nominal configuration.
    stack : str
        The stack ``cfg`` is on.
    stacks : tuple of str
        The stacks to check (``stack`` itself, ``realistic``).
    limit : float
        ``constraints.min_decay_rate_per_s``.
    """
    from aphi.config.check import slowest_decay_rate
    from aphi.config.stacks import with_stack

    worst = math.inf
    for s in stacks:
        worst = min(worst, slowest_decay_rate(cfg if s == stack else with_stack(cfg, s)))
    return min(limit - worst, PENALTY)


def _summarize(spec: DesignSpec, params: dict[str, float], cfg: AphiConfig,
               ms: list[dict[str, float | None]], seed: int) -> Evaluation:
    ok = [m for m in ms if m.get("diverged") == 0.0]
    objectives, intervals, per = {}, {}, {}
    unmeasured = set()
    for o in spec.objectives:
        raw = np.array([m[o] for m in ok if m.get(o) is not None], dtype=float)
        vals = raw[np.isfinite(raw)]     # a non-finite value is no measurement (Optuna
        if vals.size < raw.size:         # fails a trial told one)
            unmeasured.add(o)
        objectives[o] = risk(vals, spec.risk) if vals.size else PENALTY
        intervals[o] = _interval(vals, spec.risk, seed)
        per[o] = [m.get(o) for m in ms]
    c = spec.constraints
    cons: dict[str, float] = {}
    if c.remark1:
        cons["remark1"] = -float(cfg.idapbc.remark1_margin)
    diverged = float(np.mean([m.get("diverged", 1.0) or 0.0 for m in ms]))
    cons["diverged_fraction"] = diverged - c.max_diverged_fraction
    limit = spec.saturation_limit
    if limit is not None:
        sat = [m.get("rotor_saturation_fraction") for m in ms]
        worst = max((float(s) for s in sat if s is not None), default=1.0)
        cons["rotor_saturation_fraction"] = worst - limit
    if c.max_contact_loss_fraction is not None:
        losses = [m.get("contact_loss_fraction") for m in ms]
        worst = max((float(v) for v in losses if v is not None), default=1.0)
        cons["contact_loss_fraction"] = worst - c.max_contact_loss_fraction
    if c.min_normal_force_p1_N is not None:
        lows = [m.get("normal_force_p1_N") for m in ms]
        least = min((float(v) for v in lows if v is not None), default=0.0)
        cons["normal_force_p1_N"] = c.min_normal_force_p1_N - least
    per["diverged"] = [m.get("diverged") for m in ms]
    censored = {o: o in unmeasured or any(bool(m.get(f"{o}_censored")) for m in ok)
                for o in spec.objectives}
    return Evaluation(params, objectives, intervals, cons, per, config_hash(cfg), censored)
