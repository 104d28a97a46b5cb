"""Registry of experiments: ``aphi run NAME`` and ``aphi reproduce`` find them here.

An experiment is a function ``run(cfg, out_dir, progress) -> ExperimentResult`` registered with
:func:`register`, with the declaration of what it sets on the model
(:class:`~aphi.experiments.settings.ExperimentSettings`) and a ``preflight(cfg)`` that builds
everything a run needs without running it. :func:`prepare_experiment` checks all of that and
the output folder before any work; :meth:`PreparedRun.run` then writes the figures, logs,
``metrics.json`` (metrics, the paper's claims beside what was measured, run info) and
``config.json`` into a temporary folder that becomes ``out_dir`` only when complete
(:mod:`aphi.report.outputs`).
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.experiments.settings import ExperimentSettings
from aphi.provenance import provenance
from aphi.report.outputs import OutputFolder, atomic_write_text

__all__ = [
    "REGISTRY",
    "Claim",
    "Experiment",
    "ExperimentResult",
    "PreparedRun",
    "Progress",
    "UnstableLoopError",
    "check_case_stability",
    "claims_summary",
    "compare_stacks",
    "prepare_experiment",
    "register",
    "run_experiment",
    "stack_name",
]

Progress = Callable[[str, float], None]
"""``progress(task, fraction)``; fraction in [0, 1]."""


@dataclass
class Claim:
    """One statement of the paper and what this simulation measured.

    Parameters
    ----------
    statement : str
        The claim, in the paper's words.
    paper : str
        Where the paper makes it.
    measured : str
        What this run measured (or, not tested, why not).
    holds : bool or None
        True (holds), False (does not hold) or None (**not tested**: the run did not measure
        what the claim needs).
    """

    statement: str
    paper: str
    measured: str
    holds: bool | None

    @property
    def status(self) -> str:
        return {True: "holds", False: "does not hold", None: "not tested"}[self.holds]

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "status": self.status}


def claims_summary(claims: list[Claim]) -> str:
    """``claims hold`` / ``some claims do not hold`` / ... with the not-tested count."""
    if not claims:
        return "no claims"
    bad = sum(c.holds is False for c in claims)
    untested = sum(c.holds is None for c in claims)
    head = "some claims do not hold" if bad else ("claims hold" if untested < len(claims)
                                                   else "no claim tested")
    return head + (f", {untested} not tested" if untested and untested < len(claims) else "")


@dataclass
class ExperimentResult:
    """What an experiment returns to the registry (written to ``metrics.json``).

    Parameters
    ----------
    name : str
        The experiment's name.
    metrics : dict
        Its numbers (JSON-serializable).
    claims : list of Claim
        The paper's claims and whether they hold.
    figures, logs : list of str
        File names relative to the output folder.
    summary : str
        One line for the index.
    notes : list of str
        What a reader must know (left out, refused, not tested and why).
    """

    name: str
    metrics: dict[str, Any]
    claims: list[Claim] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    """File names (relative to the output folder)."""
    logs: list[str] = field(default_factory=list)
    summary: str = ""
    notes: list[str] = field(default_factory=list)


def _no_preflight(cfg: AphiConfig) -> None:
    return None


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    paper_section: str
    run: Callable[[AphiConfig, Path, Progress], ExperimentResult]
    key_metrics: tuple[str, ...] = ()
    """Per-case metrics that ``aphi reproduce`` compares between the ideal and the realistic
    flight stack (empty: the experiment is not compared)."""
    settings: ExperimentSettings | None = None
    preflight: Callable[[AphiConfig], None] = _no_preflight
    """Builds what a run needs (case configs, scenarios, log sizes) and raises ValueError
    naming the problem; runs nothing."""
    cases: Callable[[AphiConfig], dict[str, AphiConfig]] | None = None
    """The configurations of the experiment's cases as they fly (None: the model with the
    experiment's settings); each must have a loop that is stable about hover to run."""

    def case_configs(self, cfg: AphiConfig) -> dict[str, AphiConfig]:
        """Each case's configuration by name (one, ``""``, for an experiment without cases)."""
        if self.cases is not None:
            return self.cases(cfg)
        return {"": self.settings.resolve(cfg) if self.settings is not None else cfg}


REGISTRY: dict[str, Experiment] = {}


def register(name: str, title: str, paper_section: str,
             key_metrics: tuple[str, ...] = (), settings: ExperimentSettings | None = None,
             preflight: Callable[[AphiConfig], None] | None = None,
             cases: Callable[[AphiConfig], dict[str, AphiConfig]] | None = None) -> Callable[
    [Callable[[AphiConfig, Path, Progress], ExperimentResult]],
    Callable[[AphiConfig, Path, Progress], ExperimentResult],
]:
    """Register an experiment's run function under ``name`` (a decorator).

    Parameters
    ----------
    name, title, paper_section : str
        Its command-line name, its title, the paper's section it reproduces.
    key_metrics : tuple of str
        Per-case metrics ``aphi reproduce`` compares between the stacks (empty: none).
    settings : ExperimentSettings or None
        Its own settings (refusing a conflicting explicit setting).
    preflight : callable or None
        ``preflight(cfg)`` builds what a run needs and raises ValueError; runs nothing.
    cases : callable or None
        ``cases(cfg)``: each case's configuration by name, as it flies.
    """
    def deco(fn: Callable[[AphiConfig, Path, Progress], ExperimentResult]) -> Callable[
        [AphiConfig, Path, Progress], ExperimentResult
    ]:
        if name in REGISTRY:
            raise ValueError(f"experiment {name!r} registered twice")
        REGISTRY[name] = Experiment(name, title, paper_section, fn, key_metrics, settings,
                                    preflight or _no_preflight, cases)
        return fn

    return deco


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.floating | float):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def stack_name(cfg: AphiConfig) -> str:
    """``ideal``, ``realistic`` (rotor model and estimated state) or a description of a mix."""
    rotors, est = cfg.vehicle.rotors.enabled, cfg.sensing.state_source == "estimated"
    if rotors and est:
        return "realistic"
    if not rotors and not est:
        return "ideal"
    return "rotor model, true state" if rotors else "ideal actuators, estimated state"


def compare_stacks(ideal: dict[str, Any], realistic: dict[str, Any],
                   key_metrics: tuple[str, ...]) -> list[dict[str, Any]]:
    """Rows ``{case, metric, ideal, realistic, "realistic, METHOD"...}`` of two runs'
    ``metrics`` (per-case dicts; one column per actuator compensation the realistic run
    compared); ``"n/a"`` where a run has no such metric (e.g. estimator metrics of the ideal
    stack)."""
    comp = realistic.get("compensation") or {}
    methods = [k for k in comp if k != "ideal stack"]
    rows = []
    for case, m in ideal.items():
        if case in ("compensation", "mujoco") or not isinstance(m, dict) \
                or not isinstance(realistic.get(case), dict):
            continue
        for key in key_metrics:
            if key in m or key in realistic[case]:
                row = {"case": case, "metric": key, "ideal": m.get(key, "n/a"),
                       "realistic": realistic[case].get(key, "n/a")}
                for meth in methods:
                    c = comp[meth].get(case, {})
                    row[f"realistic, {meth}"] = (c.get(key, "n/a") if c.get("status", "ok")
                                                 == "ok" else f"diverged: {c['status']}")
                rows.append(row)
    return rows


@dataclass
class PreparedRun:
    """A run whose inputs and output folder were checked (:func:`prepare_experiment`)."""

    experiment: Experiment
    cfg: AphiConfig
    folder: OutputFolder
    notes: list[str]
    rosbag: bool = False
    """Also write each log as a ROS 2 bag (``rosbag2/<log>/``, :mod:`aphi.report.rosbag`)."""

    @property
    def out(self) -> Path:
        return self.folder.out

    def discard(self) -> None:
        self.folder.discard()

    def run(self, progress: Progress | None = None) -> ExperimentResult:
        """Run into the temporary folder; it becomes ``out`` when everything is written (an
        exception or an interrupt leaves ``out`` as it was)."""
        exp, cfg = self.experiment, self.cfg
        with self.folder as tmp:
            t0 = time.perf_counter()
            result = exp.run(cfg, tmp, progress or (lambda task, frac: None))
            result.notes[:0] = self.notes
            bags = []
            if self.rosbag:
                from aphi.report.rosbag import write_rosbag
                from aphi.sim.log import SimLog

                for f in result.logs:
                    stem = Path(f).stem
                    write_rosbag(SimLog.from_parquet(tmp / f), tmp / "rosbag2" / stem, cfg)
                    bags.append(f"rosbag2/{stem}")
            payload = {
                "experiment": exp.name,
                "title": exp.title,
                "paper_section": exp.paper_section,
                "metrics": result.metrics,
                "claims": [c.as_dict() for c in result.claims],
                "figures": result.figures,
                "logs": result.logs,
                "rosbags": bags,
                "notes": result.notes,
                "summary": result.summary,
                "run": {"wall_time_s": time.perf_counter() - t0,
                        "python": platform.python_version(), "stack": stack_name(cfg),
                        "provenance": provenance(cfg),
                        "config": cfg.model_dump(mode="json")},
            }
            atomic_write_text(tmp / "metrics.json", json.dumps(_jsonable(payload), indent=2))
            atomic_write_text(tmp / "config.json",
                              json.dumps(cfg.model_dump(mode="json"), indent=2))
            self.folder.info = {"stack": stack_name(cfg)}
        return result


STABILITY_OVERRIDE = ("aphi run/reproduce --no-stability-check, or prepare_experiment(..., "
                      "check_stability=False), flies it anyway")


class UnstableLoopError(ValueError):
    """A case's loop is unstable about hover (its linearization's least stable mode grows):
    refused before it flies."""


def check_case_stability(name: str, cfg: AphiConfig) -> None:
    """Raise :class:`UnstableLoopError` unless every case of experiment ``name`` has a loop
    that is internally stable about hover (:func:`aphi.config.check.loop_stability`: the
    eigenvalues of the whole compiled loop, the modes a transfer function hides included).

    Parameters
    ----------
    name : str
        A registered experiment.
    cfg : AphiConfig
        The model as the user configured it (the experiment's settings are applied here).
    """
    from aphi.config.check import loop_stability

    for case, c in REGISTRY[name].case_configs(cfg).items():
        chk = loop_stability(c)
        if chk.holds is False:
            where = f"{name}, case {case}" if case else name
            raise UnstableLoopError(
                f"{where}: the loop is unstable about hover, refused before it flies "
                f"({chk.detail}). To fix: {chk.fix}; {STABILITY_OVERRIDE}")


def prepare_experiment(name: str, cfg: AphiConfig, out_dir: Path,
                       check_stability: bool = True) -> PreparedRun:
    """Check everything a run of ``name`` needs before any work: the experiment exists, the
    user's explicit settings agree with it, its inputs build (:attr:`Experiment.preflight`),
    every case's loop is stable about hover (:func:`check_case_stability`), and ``out_dir`` can be
    written or replaced. Raises ValueError (:class:`ConfigError`,
    :class:`UnstableLoopError`, :class:`~aphi.report.outputs.OutputError`) naming the
    problem.

    Parameters
    ----------
    name : str
        A registered experiment (``aphi list``).
    cfg : AphiConfig
        The model as the user configured it.
    out_dir : Path
        The output folder (written or replaced only when the run is complete).
    check_stability : bool
        Linearize each case's loop about hover and refuse an unstable one (a second of work
        per case); False flies it anyway (to study a divergence).
    """
    # the built-in experiments are registered: importing this module imports its package
    # first, whose __init__ imports every experiment (no import back into the package here)
    if name not in REGISTRY:
        raise KeyError(f"unknown experiment {name!r}; registered: {sorted(REGISTRY)}")
    exp = REGISTRY[name]
    notes = exp.settings.check(cfg) if exp.settings is not None else []
    cfg.check_actuators()
    for c in exp.case_configs(cfg).values():
        c.check_actuators()         # (a case may set what the controller cannot fly)
    exp.preflight(cfg)
    if check_stability:
        check_case_stability(name, cfg)
    folder = OutputFolder(Path(out_dir), "run", name)
    folder.check()
    return PreparedRun(exp, cfg, folder, notes)


def run_experiment(
    name: str, cfg: AphiConfig, out_dir: Path, progress: Progress | None = None
) -> ExperimentResult:
    """Run a registered experiment into ``out_dir`` (checked first, written atomically).

    Parameters
    ----------
    name : str
        A registered experiment.
    cfg : AphiConfig
        The configuration.
    out_dir : Path
        The output folder (aphi's own or new).
    progress : callable or None
        ``progress(fraction)``.
    """
    return prepare_experiment(name, cfg, out_dir).run(progress)
