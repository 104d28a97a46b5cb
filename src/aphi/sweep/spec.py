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

import copy
import itertools
import json
import math
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from aphi.config.explicit import check_path
from aphi.config.loader import (
    ConfigError,
    apply_overrides,
    config_from_dict,
    parse_override,
    read_layers,
    read_spec,
)
from aphi.config.models import AphiConfig

__all__ = ["ParamSpec", "SweepSpec", "base_config", "base_layers", "load_spec", "sample_config",
           "samples"]



def _finite_numbers(v: Any) -> bool:
    """True for a non-empty (nested) list of finite numbers."""
    if isinstance(v, list):
        return bool(v) and all(_finite_numbers(x) for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class ParamSpec(BaseModel):
    """One swept config entry: ``values`` (grid; or picked from, for random/LHS) or a
    continuous range ``[low, high]`` (random/LHS, ``log`` for a log scale)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    key: str
    values: list[Any] | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False

    @model_validator(mode="after")
    def _check(self) -> ParamSpec:
        try:
            check_path(self.key)
        except KeyError as exc:
            raise ValueError(f"param {self.key!r}: {exc.args[0]}") from None
        if self.key == "seed":
            raise ValueError("param 'seed': every sample gets its own seed (seed + index); "
                             "vary repeats instead")
        if self.values is None and (self.low is None or self.high is None):
            raise ValueError(f"param {self.key!r}: give values (grid) or low and high")
        if self.values is not None:
            if len(self.values) == 0:
                raise ValueError(f"param {self.key!r}: values is empty")
            self._check_values()
            if self.low is not None or self.high is not None:
                raise ValueError(f"param {self.key!r}: give values or low/high, not both")
        if self.low is not None and self.high is not None:
            if not self.high > self.low:
                raise ValueError(f"param {self.key!r}: high must be > low")
            if self.log and self.low <= 0:
                raise ValueError(f"param {self.key!r}: log sampling needs low > 0")
        return self

    def _check_values(self) -> None:
        vals = self.values or []
        kinds = set()
        for v in vals:
            if isinstance(v, bool):
                kinds.add("boolean")
            elif isinstance(v, int | float):
                if not math.isfinite(float(v)):
                    raise ValueError(f"param {self.key!r}: values must be finite, got {v!r}")
                kinds.add("number")
            elif isinstance(v, str):
                kinds.add("string")
            elif isinstance(v, list) and _finite_numbers(v):
                kinds.add("list")
            else:
                raise ValueError(
                    f"param {self.key!r}: values must be numbers, strings, booleans or lists "
                    f"of finite numbers (a vector or matrix entry), got {v!r}")
        if len(kinds) > 1:
            mix = " and ".join(f"{k}s" for k in sorted(kinds))
            raise ValueError(f"param {self.key!r}: values mix {mix} ({vals!r}); give one kind")
        if len(set(map(repr, vals))) != len(vals):
            raise ValueError(f"param {self.key!r}: values repeat ({vals!r}); use repeats for "
                             "more seeds per point")



MAX_SAMPLES = 250_000
"""The most samples one sweep may have (rows, repeats included)."""


class SweepSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(min_length=1)
    scenario: str = "hover"
    base: str = "paper"
    """A preset name or a TOML file (relative paths are relative to the spec's folder)."""
    overrides: list[str] = Field(default_factory=list)
    sampling: Literal["grid", "random", "lhs"] = "grid"
    n_samples: Annotated[int, Field(ge=0, le=10_000_000)] = 0
    repeats: Annotated[int, Field(ge=1, le=100_000)] = 1
    seed: Annotated[int, Field(ge=0, le=2**64 - 1)] = 0
    chunk_size: Annotated[int, Field(ge=1, le=100_000)] = 32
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
        if len(set(self.metrics)) != len(self.metrics):
            raise ValueError(f"metrics repeat: {self.metrics}")
        keys = [p.key for p in self.param]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise ValueError(f"param keys repeat: {dup} (each entry may be swept once; give "
                             "all its values in one [[param]])")
        for item in self.overrides:
            try:
                path, _ = parse_override(item)
            except ConfigError as exc:
                raise ValueError(str(exc)) from None
            dotted = ".".join(path)
            try:
                check_path(dotted)
            except KeyError as exc:
                raise ValueError(f"overrides: {exc.args[0]}") from None
            if dotted in keys:
                raise ValueError(f"overrides: {dotted} is also a swept param; drop one")
        if self.sampling == "grid":
            if any(p.values is None for p in self.param):
                raise ValueError("grid sampling needs values for every param")
            n = math.prod(len(p.values or []) for p in self.param) * self.repeats
        elif self.n_samples < 1:
            raise ValueError(f"{self.sampling} sampling needs n_samples >= 1")
        else:
            n = self.n_samples * self.repeats
        if n > MAX_SAMPLES:
            raise ValueError(f"the sweep has {n} samples; more than {MAX_SAMPLES} (every "
                             "sample's row is kept in memory for the table and its "
                             "configuration is validated): split it into several sweeps")
        if self.seed + n - 1 > 2**64 - 1:
            raise ValueError(f"seed {self.seed} + {n} samples passes 2^64 - 1, the largest "
                             "seed")
        return self


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (errors as :class:`ConfigError`, naming the field),
    including its base configuration with the overrides.

    Parameters
    ----------
    path : str or Path
        The spec's TOML file.
    """
    p = Path(path)
    spec = read_spec(p, SweepSpec, "sweep spec")
    try:
        base_config(spec)
    except ConfigError as exc:
        raise ConfigError(f"invalid sweep spec {p}: base {spec.base!r} with its overrides:\n"
                          f"  {exc}") from None
    return spec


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
    """The sweep's samples in a fixed order: ``{"sample": i, "seed": s, key: value, ...}``.

    Parameters
    ----------
    spec : SweepSpec
        The validated spec (its sampling, parameters and seeds).
    """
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


def base_layers(spec: SweepSpec, base_json: str | None = None
                 ) -> tuple[dict[str, Any], set[str]]:
    """The raw base config (``spec.base``, or ``base_json`` when given) with the spec's
    overrides, and the paths set explicitly."""
    if base_json is None:
        data, explicit = read_layers(spec.base)
    else:
        data, explicit = json.loads(base_json), set()
    return apply_overrides(data, list(spec.overrides), explicit), explicit


def base_config(spec: SweepSpec, base_json: str | None = None) -> AphiConfig:
    """The validated base configuration of the sweep (before the swept parameters)."""
    data, explicit = base_layers(spec, base_json)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return config_from_dict(data, explicit)


def _value_literal(v: Any) -> str:
    """A sample value as a TOML literal for an override (JSON numbers, strings, booleans and
    arrays are valid TOML)."""
    return json.dumps(v)


def sample_config(spec: SweepSpec, row: dict[str, Any],
                  base: tuple[dict[str, Any], set[str]] | None = None) -> AphiConfig:
    """The validated config of one sample (raises ConfigError for an invalid combination)."""
    data, explicit = base_layers(spec) if base is None else base
    data, explicit = copy.deepcopy(data), set(explicit)
    over = [f"{p.key}={_value_literal(row[p.key])}" for p in spec.param]
    over.append(f"seed={int(row['seed'])}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return config_from_dict(apply_overrides(data, over, explicit), explicit)
