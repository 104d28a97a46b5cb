"""Sweep specifications (TOML) and their samples.

A spec names a sweepable scenario, the config entries to vary and the metrics to collect::

    name = "kT-vs-state-noise"
    scenario = "hover"            # see aphi.sweep.scenarios.SCENARIOS
    base = "paper"                # preset or TOML file the samples start from
    overrides = ["sensing.noise.velocity_mps=[0.02, 0.02, 0.02]"]
    sampling = "grid"             # grid | random | lhs
    n_samples = 0                 # random/lhs: how many; grid: all combinations
    repeats = 3                   # seeds per parameter point
    seed = 0
    chunk_size = 32
    metrics = ["rms_position_error_m", "rms_di_force_N"]

    [[param]]
    key = "idapbc.k_bar_T"
    values = [0.0, 0.5, 1.0, 2.0]     # grid; or low/high (+ log = true) for random/lhs

Each sample gets the seed ``seed + index``, recorded in the table, so any row can be rerun
alone: ``aphi sweep SPEC.toml --sample INDEX`` (bit-identical to its row).
"""

from __future__ import annotations

import itertools
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from aphi.config.loader import ConfigError

__all__ = ["ParamSpec", "SweepSpec", "load_spec", "samples"]


class ParamSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    key: str
    values: list[Any] | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False

    @model_validator(mode="after")
    def _check(self) -> ParamSpec:
        if self.values is None and (self.low is None or self.high is None):
            raise ValueError(f"param {self.key!r}: give values (grid) or low and high")
        if self.values is not None and len(self.values) == 0:
            raise ValueError(f"param {self.key!r}: values is empty")
        if self.low is not None and self.high is not None:
            if not self.high > self.low:
                raise ValueError(f"param {self.key!r}: high must be > low")
            if self.log and self.low <= 0:
                raise ValueError(f"param {self.key!r}: log sampling needs low > 0")
        return self


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str
    scenario: str = "hover"
    base: str = "paper"
    overrides: list[str] = Field(default_factory=list)
    sampling: Literal["grid", "random", "lhs"] = "grid"
    n_samples: Annotated[int, Field(ge=0)] = 0
    repeats: Annotated[int, Field(ge=1)] = 1
    seed: Annotated[int, Field(ge=0)] = 0
    chunk_size: Annotated[int, Field(ge=1)] = 32
    duration_s: Annotated[float, Field(gt=0)] | None = None
    log_every: Annotated[int, Field(ge=1)] = 10
    metrics: list[str] = Field(min_length=1)
    param: list[ParamSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _check(self) -> SweepSpec:
        from aphi.sweep.scenarios import METRICS, SCENARIOS

        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario {self.scenario!r} is not sweepable; "
                             f"sweepable: {sorted(SCENARIOS)}")
        unknown = [m for m in self.metrics if m not in METRICS]
        if unknown:
            raise ValueError(f"unknown metrics {unknown}; available: {sorted(METRICS)}")
        if self.sampling == "grid":
            if any(p.values is None for p in self.param):
                raise ValueError("grid sampling needs values for every param")
        elif self.n_samples < 1:
            raise ValueError(f"{self.sampling} sampling needs n_samples >= 1")
        return self


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (errors as :class:`ConfigError`, naming the field)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"sweep spec not found: {p}")
    try:
        return SweepSpec.model_validate(tomllib.loads(p.read_text()))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    except ValidationError as exc:
        lines = [f"{'.'.join(str(x) for x in e['loc']) or '<root>'}: "
                 f"{e['msg'].removeprefix('Value error, ')}" for e in exc.errors()]
        raise ConfigError(f"invalid sweep spec {p}:\n  " + "\n  ".join(lines)) from None


def _unit(spec: SweepSpec, rng: np.random.Generator) -> np.ndarray:
    n, d = spec.n_samples, len(spec.param)
    if spec.sampling == "random":
        return rng.random((n, d))
    # Latin hypercube: one sample in each of n strata per dimension, strata shuffled
    u = (np.arange(n)[:, None] + rng.random((n, d))) / n
    for j in range(d):
        u[:, j] = u[rng.permutation(n), j]
    return u


def samples(spec: SweepSpec) -> list[dict[str, Any]]:
    """The sweep's samples in a fixed order: ``{"sample": i, "seed": s, key: value, ...}``."""
    points: list[dict[str, Any]] = []
    if spec.sampling == "grid":
        keys = [p.key for p in spec.param]
        for combo in itertools.product(*[p.values or [] for p in spec.param]):
            points.append(dict(zip(keys, combo, strict=True)))
    else:
        rng = np.random.default_rng(spec.seed)
        u = _unit(spec, rng)
        for row in u:
            point = {}
            for p, x in zip(spec.param, row, strict=True):
                if p.values is not None:
                    point[p.key] = p.values[min(int(x * len(p.values)), len(p.values) - 1)]
                else:
                    lo, hi = float(p.low or 0.0), float(p.high or 0.0)
                    if p.log:
                        point[p.key] = float(math.exp(math.log(lo)
                                                      + x * (math.log(hi) - math.log(lo))))
                    else:
                        point[p.key] = lo + float(x) * (hi - lo)
            points.append(point)
    out: list[dict[str, Any]] = []
    for point in points:
        for _ in range(spec.repeats):
            i = len(out)
            out.append({"sample": i, "seed": spec.seed + i, **point})
    return out
