"""Registry of experiments: ``aphi run NAME`` and ``aphi reproduce`` find them here.

An experiment is a function ``run(cfg, out_dir, progress) -> ExperimentResult`` registered with
:func:`register`. It writes its figures and logs into ``out_dir``; :func:`run_experiment` adds
``metrics.json`` (metrics, the paper's claims beside what was measured, run info).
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

__all__ = [
    "REGISTRY",
    "Claim",
    "Experiment",
    "ExperimentResult",
    "Progress",
    "compare_stacks",
    "register",
    "run_experiment",
    "stack_name",
]

Progress = Callable[[str, float], None]
"""``progress(task, fraction)``; fraction in [0, 1]."""


@dataclass
class Claim:
    """One statement of the paper and what this simulation measured."""

    statement: str
    paper: str
    measured: str
    holds: bool


@dataclass
class ExperimentResult:
    name: str
    metrics: dict[str, Any]
    claims: list[Claim] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    """File names (relative to the output folder)."""
    logs: list[str] = field(default_factory=list)
    summary: str = ""
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    paper_section: str
    run: Callable[[AphiConfig, Path, Progress], ExperimentResult]
    key_metrics: tuple[str, ...] = ()
    """Per-case metrics that ``aphi reproduce`` compares between the ideal and the realistic
    flight stack (empty: the experiment is not compared)."""


REGISTRY: dict[str, Experiment] = {}


def register(name: str, title: str, paper_section: str,
             key_metrics: tuple[str, ...] = ()) -> Callable[
    [Callable[[AphiConfig, Path, Progress], ExperimentResult]],
    Callable[[AphiConfig, Path, Progress], ExperimentResult],
]:
    def deco(fn: Callable[[AphiConfig, Path, Progress], ExperimentResult]) -> Callable[
        [AphiConfig, Path, Progress], ExperimentResult
    ]:
        if name in REGISTRY:
            raise ValueError(f"experiment {name!r} registered twice")
        REGISTRY[name] = Experiment(name, title, paper_section, fn, key_metrics)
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
    """Rows ``{case, metric, ideal, realistic}`` of two runs' ``metrics`` (per-case dicts);
    ``"n/a"`` where a run has no such metric (e.g. estimator metrics of the ideal stack)."""
    rows = []
    for case, m in ideal.items():
        if not isinstance(m, dict) or not isinstance(realistic.get(case), dict):
            continue
        for key in key_metrics:
            if key in m or key in realistic[case]:
                rows.append({"case": case, "metric": key, "ideal": m.get(key, "n/a"),
                             "realistic": realistic[case].get(key, "n/a")})
    return rows


def run_experiment(
    name: str, cfg: AphiConfig, out_dir: Path, progress: Progress | None = None
) -> ExperimentResult:
    """Run a registered experiment into ``out_dir`` and write ``metrics.json`` there."""
    from aphi import experiments  # noqa: F401  (registers the built-in experiments)

    if name not in REGISTRY:
        raise KeyError(f"unknown experiment {name!r}; registered: {sorted(REGISTRY)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = REGISTRY[name].run(cfg, out_dir, progress or (lambda task, frac: None))
    payload = {
        "experiment": name,
        "title": REGISTRY[name].title,
        "paper_section": REGISTRY[name].paper_section,
        "metrics": result.metrics,
        "claims": [asdict(c) for c in result.claims],
        "figures": result.figures,
        "logs": result.logs,
        "notes": result.notes,
        "summary": result.summary,
        "run": {"wall_time_s": time.perf_counter() - t0, "python": platform.python_version(),
                "stack": stack_name(cfg), "config": cfg.model_dump(mode="json")},
    }
    (out_dir / "metrics.json").write_text(json.dumps(_jsonable(payload), indent=2))
    (out_dir / "config.json").write_text(json.dumps(cfg.model_dump(mode="json"), indent=2))
    return result
