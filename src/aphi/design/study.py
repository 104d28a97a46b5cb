"""``aphi design``: the search (Optuna's NSGA-II over the batched loop), its storage, resume,
the Pareto front, the chosen design and its verification on held-out scenarios.

Why Optuna: a maintained implementation of constrained multi-objective samplers (NSGA-II
with constraint domination), ask/tell so that a whole generation is one batch of the
compiled loop, and RDB storage (SQLite here) so that a study killed half-way resumes where
it stopped. One generation is drawn by a sampler seeded with ``(seed, generation)`` and all
its candidates are asked before the first is evaluated, so a run killed during an evaluation
and resumed (``--resume``: the generation's asked candidates are evaluated again) gives the
same trials, and the same front, as a straight run.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.loader import ConfigError
from aphi.design.evaluate import Evaluation, LocalProcesses, evaluate, satisfied
from aphi.design.spec import DesignSpec, candidate_config, nominal_config

__all__ = ["DesignResult", "open_storage", "pareto_front", "rerun_trial", "run_design"]

ProgressFn = Callable[[int, int], None]

LOCAL_PROCESSES_MIN_RUNS = 256
"""Runs per generation from which a study without a cluster spreads them over local worker
processes (:class:`~aphi.design.evaluate.LocalProcesses`): starting the workers (importing
aphi, loading the kernels) takes seconds, which a smaller generation does not win back."""


@dataclass
class DesignResult:
    """What a finished study wrote and found.

    Parameters
    ----------
    out : Path
        The study's folder.
    n_trials : int
        Candidates evaluated.
    n_feasible : int
        Of them, those that satisfy every constraint.
    front : list of dict
        The Pareto front's rows (as in ``trials.parquet``), smallest first objective first.
    chosen : dict or None
        The chosen design's variables (the front's first row); None without a front.
    verification : dict or None
        The chosen design against the paper's big ``N`` on the held-out scenarios.
    """

    out: Path
    n_trials: int
    n_feasible: int
    front: list[dict[str, Any]]
    chosen: dict[str, Any] | None
    verification: dict[str, Any] | None


def pareto_front(values: np.ndarray, feasible: np.ndarray) -> np.ndarray:
    """Indices of the feasible rows of ``values`` (one row per trial, objectives minimized)
    that no other feasible row dominates (no worse in every objective, better in one).

    Parameters
    ----------
    values : ndarray
        ``(n, m)`` objective values.
    feasible : ndarray
        ``(n,)`` bool: the trial satisfies every constraint.
    """
    idx = np.nonzero(feasible)[0]
    keep = []
    for i in idx:
        v = values[i]
        dominated = np.any(np.all(values[idx] <= v, axis=1) & np.any(values[idx] < v, axis=1))
        if not dominated:
            keep.append(int(i))
    return np.array(keep, dtype=int)


def _optuna() -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _suggest(trial: Any, spec: DesignSpec) -> dict[str, float]:
    return {v.name: float(trial.suggest_float(v.name, v.low, v.high, log=v.log))
            for v in spec.variable}


def _generation(study: Any, spec: DesignSpec, g: int) -> list[Any]:
    """The trials of generation ``g``: those already asked (a run killed during their
    evaluation) or a full population drawn now by a sampler seeded with ``(seed, g)``."""
    optuna = _optuna()
    running = [t for t in study.get_trials(deepcopy=False)
               if t.state == optuna.trial.TrialState.RUNNING]
    if len(running) == spec.population:
        return [optuna.trial.Trial(study, t._trial_id) for t in sorted(running,
                                                                        key=lambda t: t.number)]
    for t in running:                 # killed while its generation was drawn: drawn again
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    study.sampler = optuna.samplers.NSGAIISampler(population_size=spec.population,
                                                  seed=spec.seed * 100_003 + g)
    return [study.ask() for _ in range(spec.population)]


def _tell(study: Any, trials: list[Any], evals: list[Evaluation]) -> None:
    for t, e in zip(trials, evals, strict=True):
        for name, c in e.constraints.items():
            t.set_constraint(name, c)
        for name, ci in e.intervals.items():
            t.set_user_attr(f"ci_{name}", list(ci))
        t.set_user_attr("constraints", e.constraints)
        t.set_user_attr("config_hash", e.config_hash)
        study.tell(t, list(e.objectives.values()))


STORAGE_TIMEOUT_S = 10
"""How long opening a server storage may wait for its database (s)."""


def open_storage(url: str) -> Any:
    """Optuna's RDB storage at ``url``, its connection wait bounded by
    :data:`STORAGE_TIMEOUT_S` (:class:`ConfigError` naming the URL when it cannot be opened).

    Parameters
    ----------
    url : str
        A SQLAlchemy database URL (``sqlite:///...``, ``postgresql://...``).
    """
    optuna = _optuna()
    dialect = url.partition("://")[0].split("+")[0]
    connect = ({"timeout": STORAGE_TIMEOUT_S} if dialect == "sqlite" else
               {"connect_timeout": STORAGE_TIMEOUT_S} if dialect in ("postgresql", "mysql")
               else {})
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": connect})
    except Exception as exc:          # a missing driver, a refused connection, a bad URL
        raise ConfigError(f"storage {url!r} cannot be opened: {type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''}") from None


def _table(spec: DesignSpec, study: Any) -> list[dict[str, Any]]:
    optuna = _optuna()
    rows = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        cons = t.user_attrs.get("constraints", {})
        row: dict[str, Any] = {"trial": t.number, "generation": t.number // spec.population,
                               **t.params}
        row.update({o: v for o, v in zip(spec.objectives, t.values, strict=True)})
        row.update({f"{o}_ci_low": t.user_attrs[f"ci_{o}"][0] for o in spec.objectives})
        row.update({f"{o}_ci_high": t.user_attrs[f"ci_{o}"][1] for o in spec.objectives})
        row.update({f"constraint_{k}": v for k, v in cons.items()})
        row["feasible"] = satisfied(cons)
        row["config_hash"] = t.user_attrs.get("config_hash", "")
        rows.append(row)
    return rows


def _parquet(rows: list[dict[str, Any]]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(rows), buf)
    return buf.getvalue()


def _front_figure(spec: DesignSpec, rows: list[dict[str, Any]], front: list[int]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    o = spec.objectives
    fig, ax = plt.subplots(figsize=(6, 4.5))
    x = o[0]
    y = o[1] if len(o) > 1 else o[0]
    for feas, color, label in ((False, "0.75", "infeasible"), (True, "C0", "feasible")):
        pts = [r for r in rows if r["feasible"] == feas]
        ax.scatter([r[x] for r in pts], [r[y] for r in pts], c=color, s=12, label=label)
    fr = sorted((rows[i] for i in front), key=lambda r: r[x])
    ax.plot([r[x] for r in fr], [r[y] for r in fr], "o-", c="C3", ms=5, label="Pareto front")
    ax.set_xlabel(f"{x} ({spec.risk})")
    ax.set_ylabel(f"{y} ({spec.risk})")
    ax.set_title(f"design {spec.name}: {len(rows)} candidates, {len(fr)} on the front")
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _cell(spec: DesignSpec, chosen: dict[str, float], engine: str, stack: str,
          client: Any = None) -> dict[str, Any]:
    """The chosen design (its variables ``chosen``) against the paper's big-``N`` case of
    the task's experiment, on the held-out scenarios (the same draws for both), in one
    engine on one stack, with its claims."""
    from aphi.design.tasks import TASKS

    sp = spec.on_stack(stack)
    nominal = nominal_config(sp)
    mine = candidate_config(sp, chosen, None, nominal)
    paper = TASKS[spec.task].reference(nominal)
    # (the stability constraint on this cell's stack only)
    design, ref = evaluate(sp, [chosen, {"paper big N": 0.0}], holdout=True,
                           configs=[mine, paper], engine=engine, stability_stacks=(stack,),
                           client=client)
    where = {"engine": engine, "stack": stack}
    out: dict[str, Any] = where | {
        "chosen": {"objectives": design.objectives, "intervals": design.intervals,
                   "constraints": design.constraints, "feasible": design.feasible,
                   "censored": design.censored},
        "paper_big_N": {"objectives": ref.objectives, "intervals": ref.intervals,
                        "constraints": ref.constraints, "feasible": ref.feasible,
                        "censored": ref.censored},
        "claims": []}
    broken = {k: v for k, v in design.constraints.items() if v > 0.0}
    out["claims"].append(where | {
        "claim": "the chosen design satisfies every constraint on the held-out scenarios",
        "detail": ("every constraint holds" if not broken else "over its limit by " + ", ".join(
            f"{k} {v:.3g}" for k, v in broken.items())),
        "verdict": "holds" if not broken else "does not hold"})
    # a comparison where a side diverged (its objective is the penalty) tests nothing
    diverged = any(d for e in (design, ref) for d in e.per_scenario.get("diverged", []))
    for o in spec.objectives:
        a, b = design.objectives[o], ref.objectives[o]
        (a_lo, a_hi), (b_lo, b_hi) = design.intervals[o], ref.intervals[o]
        change = (a - b) / b if math.isfinite(b) and b != 0 else None
        censored = design.censored.get(o, False) or ref.censored.get(o, False)
        tested = (design.feasible and not diverged and not censored
                  and all(math.isfinite(v) for v in (a, b, a_hi, b_lo)))
        out["claims"].append(where | {
            "claim": f"the chosen design lowers {o} ({spec.risk}) on held-out scenarios, "
                     "beyond both designs' 95 % intervals",
            "chosen": a, "paper_big_N": b, "relative_change": change,
            "chosen_interval": [a_lo, a_hi], "paper_big_N_interval": [b_lo, b_hi],
            "verdict": ("not tested" if not tested else
                        "holds" if a_hi < b_lo else "does not hold")}
            | ({} if tested else {"why": _untested(design.feasible, diverged, censored)}))
    return out


def _untested(feasible: bool, diverged: bool, censored: bool) -> str:
    """Why a cell's comparison of an objective tests nothing."""
    return ("the chosen design breaks a constraint here" if not feasible else
            "a design diverged in a held-out scenario" if diverged else
            "a scenario's value is no measurement (a settling time that had not settled by the "
            "end of the run is a bound; a push that barely moved the pitch identifies nothing)"
            if censored else "an objective is not finite")


def _verification(spec: DesignSpec, chosen: dict[str, float],
                  progress: Callable[[], None] | None = None, client: Any = None
                  ) -> dict[str, Any]:
    """The chosen design against the paper's big ``N`` on the held-out scenarios, in every
    engine on every stack the spec verifies on (:attr:`DesignSpec.verification_cells`); the
    claims of every cell in one list."""
    cells = []
    for engine, stack in spec.verification_cells:
        cells.append(_cell(spec, chosen, engine, stack, client))
        if progress is not None:
            progress()
    return {"searched_on": {"engine": "builtin", "stack": spec.stack},
            "scenarios": spec.holdout_scenarios, "risk": spec.risk, "cells": cells,
            "claims": [c for cell in cells for c in cell["claims"]]}


def run_design(spec: DesignSpec, out: Path, resume: bool = False,
               progress: ProgressFn | None = None, spec_text: str = "", workers: int = 0,
               scheduler: str | None = None, wait_workers_s: float = 60.0) -> DesignResult:
    """Run (or, with ``resume``, continue) the study ``spec`` into the folder ``out``:
    ``study.db`` (Optuna's storage), ``trials.parquet``, ``front.parquet``, ``front.png``,
    ``chosen.toml`` (the front's design with the smallest first objective, a configuration
    ``aphi`` loads), ``verification.json`` and (last) ``summary.json``.

    Parameters
    ----------
    spec : DesignSpec
        The validated spec.
    out : Path
        The output folder (new, empty, or this study's with ``resume``).
    resume : bool
        Continue the study in ``out``.
    progress : callable or None
        ``progress(steps done, steps)``: the generations, then the verification's cells.
    spec_text : str
        The spec's TOML, kept in the folder as ``spec.toml``.
    workers : int
        ``> 0``: run the built-in loop's groups of runs on a local Dask cluster of that many
        processes (:func:`aphi.sweep.cluster.dask_client`); 0: here (or ``scheduler``).
    scheduler : str or None
        The address of a running Dask scheduler (``tcp://HOST:PORT``), instead of
        ``workers``; checked before the folder is touched.
    wait_workers_s : float
        How long that scheduler may have no worker before the study is refused (s).
    """
    from aphi.config.template import config_toml
    from aphi.sim.loop import threads
    from aphi.sweep.cluster import dask_client, scheduler_address
    from aphi.sweep.folder import DesignFolder

    optuna = _optuna()
    spec_json = spec.model_dump_json()
    if scheduler:
        scheduler_address(scheduler)
    storage = None
    if spec.storage is not None:          # a storage outside the folder: checked first
        storage = open_storage(spec.storage)
        if spec.name in optuna.study.get_all_study_names(storage) and not resume:
            raise ConfigError(f"storage {spec.storage!r} already holds a study named "
                              f"{spec.name!r}; pass --resume to continue it or rename the "
                              "spec")
    folder = DesignFolder(out, spec.name)
    # the cluster (connected, with a first worker) before the folder is touched
    client, cluster = dask_client(workers, scheduler, wait_workers_s)
    closing: list[Any] = [x for x in (client, cluster) if x is not None]
    try:
        folder.open(resume, spec_json)
    except BaseException:
        for c in closing:
            c.close()
        raise
    try:
        if (client is None and threads() > 1
                and spec.population * spec.scenarios >= LOCAL_PROCESSES_MIN_RUNS):
            # no cluster: the runs on local processes of one loop thread each
            client = LocalProcesses(threads())
            closing.insert(0, client)
        if not folder.intact("spec.json"):
            folder.write("spec.json", spec_json.encode())
        if spec_text and not folder.has("spec.toml"):
            folder.write("spec.toml", spec_text.encode())
        if spec.storage is None:
            for rel in ("study.db", "study.db-journal"):
                if rel not in folder.manifest["files"]:
                    folder.will_write(rel)
            storage = open_storage(f"sqlite:///{(folder.out / 'study.db').resolve()}")
        study = optuna.create_study(storage=storage, study_name=spec.name,
                                    directions=["minimize"] * len(spec.objectives),
                                    load_if_exists=True)
        done = len(study.get_trials(deepcopy=False,
                                    states=(optuna.trial.TrialState.COMPLETE,)))
        steps = spec.generations + len(spec.verification_cells)
        for g in range(done // spec.population, spec.generations):
            trials = _generation(study, spec, g)
            params = [_suggest(t, spec) for t in trials]
            _tell(study, trials, evaluate(spec, params, client=client))
            if progress is not None:
                progress(g + 1, steps)
        rows = _table(spec, study)
        values = np.array([[r[o] for o in spec.objectives] for r in rows], dtype=float)
        feasible = np.array([r["feasible"] for r in rows], dtype=bool)
        front = [int(i) for i in pareto_front(values, feasible)] if rows else []
        for i, r in enumerate(rows):
            r["on_front"] = i in front
        folder.write("trials.parquet", _parquet(rows))
        front_rows = sorted((rows[i] for i in front), key=lambda r: r[spec.objectives[0]])
        folder.write("front.parquet", _parquet(front_rows))
        folder.write("front.png", _front_figure(spec, rows, front))
        chosen = verification = None
        if front_rows:
            best = front_rows[0]
            chosen = {v.name: float(best[v.name]) for v in spec.variable}
            nominal = nominal_config(spec)
            cfg = candidate_config(spec, chosen, None, nominal)
            folder.write("chosen.toml", (
                f"# aphi design {spec.name}: trial {best['trial']} (the front's smallest "
                f"{spec.objectives[0]}, {spec.risk} over {spec.scenarios} scenarios)\n"
                + config_toml(cfg)).encode())
            counted = [spec.generations]

            def cell_done() -> None:
                counted[0] += 1
                if progress is not None:
                    progress(counted[0], steps)

            verification = _verification(spec, chosen, cell_done, client)
            folder.write("verification.json", json.dumps(verification, indent=2).encode())
        summary = {"name": spec.name, "trials": len(rows), "feasible": int(feasible.sum()),
                   "front": front_rows, "chosen": chosen, "objectives": spec.objectives,
                   "risk": spec.risk, "generations": spec.generations}
        folder.write("summary.json", json.dumps(summary, indent=2, default=float).encode())
        if spec.storage is None:
            folder.wrote("study.db")
        folder.complete()
    finally:
        for c in closing:
            c.close()
        folder.close()
    return DesignResult(folder.out, len(rows), int(feasible.sum()), front_rows, chosen,
                        verification)


def rerun_trial(spec: DesignSpec, out: Path, trial: int) -> dict[str, Any]:
    """Trial ``trial`` of the finished study in ``out`` run again alone: its candidate on the
    search's scenarios in a batch of its own. Returns its variables, objectives, intervals,
    constraints and feasibility, the values ``trials.parquet`` stored for it, and whether
    they are equal (``same_as_stored``). Nothing is written.

    Parameters
    ----------
    spec : DesignSpec
        The study's spec (the one ``out`` holds, or :class:`ConfigError`).
    out : Path
        The study's folder (with ``trials.parquet``).
    trial : int
        The trial's number (its ``trial`` column).
    """
    import pyarrow.parquet as pq

    from aphi.design.spec import spec_as_now

    out = Path(out)
    try:
        stored_spec = json.loads((out / "spec.json").read_text("utf-8"))
        rows = pq.read_table(out / "trials.parquet").to_pylist()
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--trial: {out} holds no finished design study ({exc})") from None
    if spec_as_now(stored_spec) != json.loads(spec.model_dump_json()):
        raise ConfigError(f"--trial: {out} holds a different design spec")
    found = [r for r in rows if r["trial"] == trial]
    if not found:
        numbers = sorted(r["trial"] for r in rows)
        raise ConfigError(f"--trial must be one of the study's trials ({len(numbers)}, "
                          f"{numbers[0] if numbers else '-'} to "
                          f"{numbers[-1] if numbers else '-'}); got {trial}")
    row = found[0]
    params = {v.name: float(row[v.name]) for v in spec.variable}
    (ev,) = evaluate(spec, [params])
    again = {"objectives": ev.objectives,
             "intervals": {o: list(ev.intervals[o]) for o in spec.objectives},
             "constraints": ev.constraints, "feasible": ev.feasible}
    stored = {"objectives": {o: row[o] for o in spec.objectives},
              "intervals": {o: [row[f"{o}_ci_low"], row[f"{o}_ci_high"]]
                            for o in spec.objectives},
              "constraints": {k.removeprefix("constraint_"): v for k, v in row.items()
                              if k.startswith("constraint_") and v is not None},
              "feasible": bool(row["feasible"])}
    return {"trial": trial, "variables": params, **again, "stored": stored,
            "same_as_stored": _same(again, stored)}


def _same(a: Any, b: Any) -> bool:
    """``a == b`` for nested dicts and lists of numbers, a NaN equal to a NaN (an interval of
    fewer than two scenarios that ran is NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)
