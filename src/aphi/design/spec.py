"""Design specifications (TOML): the task, the decision variables, the objectives, the
constraints, the uncertainty and the budget of ``aphi design``.

    name = "ceiling-N"
    task = "ceiling"              # ceiling (the ceiling slide) | hover_push
    base = "paper"                # preset or TOML file the candidates start from
    stack = "ideal"               # ideal | realistic
    overrides = []                # config entries set for every candidate
    seed = 0
    trials = 400                  # the budget: candidate evaluations
    population = 40               # candidates per generation (one batch of the loop)
    scenarios = 32                # randomized scenarios per candidate
    holdout_scenarios = 32        # scenarios of the verification, never used in the search
    risk = "worst_decile"         # mean | worst_decile | cvar10 over the scenarios
    objectives = ["normal_force_rmse_N", "contact_loss_fraction"]
    verify_engines = ["builtin", "mujoco"]   # the verification's physics engines
    verify_stacks = ["ideal", "realistic"]   # and stacks (each engine on each stack)

    [constraints]
    remark1 = true                        # K_bar_R - k_d N positive definite
    max_diverged_fraction = 0.0           # scenarios that stopped early or never touched
    # max_rotor_saturation_fraction = 0.01  (realistic stack only: the rotor model)

    [[variable]]
    key = "idapbc.N"
    elements = [[0, 0], [1, 1]]   # one value for N_xx and N_yy (a diagonal N stays SPD)
    low = 0.002
    high = 0.03
    log = true

    [[uncertainty]]
    key = "vehicle.m"
    relative = 0.1                # uniform in [0.9, 1.1] x the candidate's value

Every scenario also draws its own noise seed. The same scenarios serve every candidate
(common random numbers): candidates are compared on the same draws.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from aphi.config.explicit import check_path, get_path, set_path
from aphi.config.loader import (
    ConfigError,
    apply_overrides,
    config_from_dict,
    parse_override,
    read_layers,
)
from aphi.config.models import AphiConfig

__all__ = [
    "ConstraintSpec",
    "DesignSpec",
    "UncertaintySpec",
    "VariableSpec",
    "base_layers",
    "candidate_config",
    "in_scenario",
    "nominal_config",
    "perturbed",
    "scenario_draws",
    "spec_as_now",
]



class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class VariableSpec(_Strict):
    """One decision variable: a number in ``[low, high]`` (``log``: on a log scale) written to
    the config entry ``key``, or to the listed ``elements`` of a vector or matrix entry (one
    value for each of them: a diagonal ``N`` with positive elements stays positive
    definite)."""

    key: str
    elements: list[list[int]] | None = None
    low: float
    high: float
    log: bool = False

    @model_validator(mode="after")
    def _check(self) -> VariableSpec:
        try:
            check_path(self.key)
        except KeyError as exc:
            raise ValueError(f"variable {self.key!r}: {exc.args[0]}") from None
        if self.key == "seed":
            raise ValueError("variable 'seed': every scenario draws its own seed")
        if not self.high > self.low:
            raise ValueError(f"variable {self.name!r}: the range is empty (high must be > "
                             f"low, got [{self.low:g}, {self.high:g}])")
        if self.log and self.low <= 0:
            raise ValueError(f"variable {self.name!r}: log = true needs low > 0")
        if self.elements is not None and (not self.elements or any(
                not 1 <= len(e) <= 2 or any(i < 0 for i in e) for e in self.elements)):
            raise ValueError(f"variable {self.key!r}: elements must be a non-empty list of "
                             "[i] or [i, j] indices (non-negative)")
        return self

    @property
    def name(self) -> str:
        """The variable's name: its key with its first element, e.g. ``idapbc.N[0,0]``."""
        if not self.elements:
            return self.key
        return f"{self.key}[{','.join(str(i) for i in self.elements[0])}]"


class UncertaintySpec(_Strict):
    """One uncertain config entry, drawn per scenario uniformly in ``value * [1 - relative,
    1 + relative]`` or ``value + [-absolute, absolute]`` (each element of a vector or matrix
    alike)."""

    key: str
    relative: Annotated[float, Field(ge=0.0, lt=1.0)] | None = None
    absolute: Annotated[float, Field(ge=0.0)] | None = None

    @model_validator(mode="after")
    def _check(self) -> UncertaintySpec:
        try:
            check_path(self.key)
        except KeyError as exc:
            raise ValueError(f"uncertainty {self.key!r}: {exc.args[0]}") from None
        if (self.relative is None) == (self.absolute is None):
            raise ValueError(f"uncertainty {self.key!r}: give relative or absolute (one)")
        return self


class ConstraintSpec(_Strict):
    """What every design must satisfy (a candidate that does not is infeasible)."""

    remark1: bool = True
    """``K_bar_R - k_d N`` positive definite (Remark 1: the injected damping dissipates)."""
    max_rotor_saturation_fraction: Annotated[float, Field(ge=0.0, le=1.0)] | None = None
    """The largest fraction of steps with a saturated rotor, worst scenario; it needs the
    rotor model (the realistic stack), where it is 0.01 unless set."""
    max_contact_loss_fraction: Annotated[float, Field(ge=0.0, le=1.0)] | None = None
    """The largest contact-loss fraction, worst scenario."""
    min_normal_force_p1_N: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] | None = None
    """The normal force the tool keeps over 99 % of the slide (its 1st percentile from the
    slide's start, or the first touch if later, to its end; samples without contact count as
    0 N), worst scenario, at least this (N): a margin against lift-off where the surface
    turns away faster than the pressing force can accelerate the vehicle after it. Below the
    pressing force (about the slide's mean normal force, by statics)."""
    max_diverged_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    """The largest fraction of scenarios that stopped early (diverged) or never touched."""
    min_decay_rate_per_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    """The loop about hover's least stable mode decays at least this fast (1/s; 0: stable):
    :func:`aphi.config.check.slowest_decay_rate` of the nominal vehicle, on the stacks
    :attr:`DesignSpec.stability_stacks`. None: not a constraint."""


ENGINES: tuple[Literal["builtin", "mujoco"], ...] = ("builtin", "mujoco")
STACKS: tuple[Literal["ideal", "realistic"], ...] = ("ideal", "realistic")

MAX_EVALUATIONS = 2_000_000
"""The most runs (candidates x scenarios) one study may make."""


class DesignSpec(_Strict):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
    task: Literal["ceiling", "hover_push"] = "ceiling"
    """The flight (:mod:`aphi.design.tasks`): its objectives, engines and reference."""
    base: str = "paper"
    """A preset name or a TOML file (relative paths are relative to the spec's folder)."""
    stack: Literal["ideal", "realistic"] = "ideal"
    overrides: list[str] = Field(default_factory=list)
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0
    trials: Annotated[int, Field(ge=1, le=100_000)] = 400
    population: Annotated[int, Field(ge=2, le=10_000)] = 40
    scenarios: Annotated[int, Field(ge=1, le=10_000)] = 32
    holdout_scenarios: Annotated[int, Field(ge=1, le=10_000)] = 32
    risk: Literal["mean", "worst_decile", "cvar10"] = "worst_decile"
    objectives: list[str] = Field(default_factory=lambda: ["normal_force_rmse_N",
                                                           "contact_loss_fraction"])
    """Metrics of the task to minimize; not given: the task's defaults."""
    storage: str | None = None
    """Optuna's storage as an RDB URL (a server database, e.g. ``postgresql://user@host/db``,
    for a study shared by several machines; ``sqlite:///path.db``); none: ``study.db`` in the
    output folder."""
    verify_engines: list[Literal["builtin", "mujoco"]] = Field(
        default_factory=lambda: list(ENGINES))
    """The physics engines the chosen design is verified on (held-out scenarios); not given:
    every engine that can fly the task."""
    verify_stacks: list[Literal["ideal", "realistic"]] = Field(
        default_factory=lambda: list(STACKS))
    """The stacks it is verified on, each with every engine of ``verify_engines``."""
    constraints: ConstraintSpec = Field(default_factory=ConstraintSpec)
    variable: list[VariableSpec] = Field(min_length=1)
    uncertainty: list[UncertaintySpec] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _task_defaults(cls, data: Any) -> Any:
        """The task's objectives and engines where the spec names none."""
        from aphi.design.tasks import TASKS

        name = data.get("task", "ceiling") if isinstance(data, dict) else None
        task = TASKS.get(name) if isinstance(name, str) else None
        if task is not None:
            data = {"objectives": list(task.default_objectives),
                    "verify_engines": list(task.engines)} | data
        return data

    @model_validator(mode="after")
    def _check(self) -> DesignSpec:
        from aphi.design.tasks import TASKS

        task = TASKS[self.task]
        unknown = [o for o in self.objectives if o not in task.objectives]
        if unknown:
            raise ValueError(f"unknown objectives {unknown} for task {self.task!r}; "
                             f"available: {sorted(task.objectives)}")
        cannot = [e for e in self.verify_engines if e not in task.engines]
        if cannot:
            raise ValueError(f"verify_engines: task {self.task!r} cannot be flown in "
                             f"{cannot} (it runs in {list(task.engines)})")
        for name in ("max_contact_loss_fraction", "min_normal_force_p1_N"):
            if not task.contact and getattr(self.constraints, name) is not None:
                raise ValueError(f"constraints.{name}: task {self.task!r} keeps no contact")
        if not self.objectives or len(set(self.objectives)) != len(self.objectives):
            raise ValueError(f"objectives must be one or more, none repeated: {self.objectives}")
        for name in ("verify_engines", "verify_stacks"):
            items = getattr(self, name)
            if not items or len(set(items)) != len(items):
                raise ValueError(f"{name} must be one or more, none repeated: {items}")
        names = [v.name for v in self.variable]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"variables repeat: {dup}")
        if self.trials % self.population:
            raise ValueError(f"trials ({self.trials}) must be a multiple of population "
                             f"({self.population}): a generation is evaluated as one batch")
        if self.stack == "ideal" and self.constraints.max_rotor_saturation_fraction is not None:
            raise ValueError("constraints.max_rotor_saturation_fraction needs the rotor model: "
                             "set stack = \"realistic\" or drop it")
        if self.storage is not None:
            dialect, sep, rest = self.storage.partition("://")
            if not sep or not dialect or not rest:
                raise ValueError(f"storage {self.storage!r} is not a database URL "
                                 "(dialect://...)")
            if dialect == "sqlite" and not Path(rest.removeprefix("/")).parent.is_dir():
                raise ValueError(f"storage {self.storage!r}: its folder does not exist")
        runs = self.trials * self.scenarios
        if runs > MAX_EVALUATIONS:
            raise ValueError(f"the study makes {runs} runs (trials x scenarios), more than "
                             f"{MAX_EVALUATIONS}")
        for item in self.overrides:
            try:
                path, _ = parse_override(item)
                check_path(".".join(path))
            except (ConfigError, KeyError) as exc:
                msg = exc.args[0] if isinstance(exc, KeyError) else str(exc)
                raise ValueError(f"overrides: {msg}") from None
        return self

    @property
    def generations(self) -> int:
        """Generations of the search (``trials / population``)."""
        return self.trials // self.population

    @property
    def verification_cells(self) -> list[tuple[str, str]]:
        """The verification's ``(engine, stack)`` pairs, in order."""
        return [(e, s) for s in self.verify_stacks for e in self.verify_engines]

    def on_stack(self, stack: str) -> DesignSpec:
        """This spec with another stack (its constraints as they read there: the rotor
        saturation limit is 0.01 on the realistic stack unless set).

        Parameters
        ----------
        stack : str
            ``ideal`` or ``realistic``.
        """
        return self.model_copy(update={"stack": stack})

    @property
    def stability_stacks(self) -> tuple[str, ...]:
        """Where the search checks ``constraints.min_decay_rate_per_s``: on ``stack`` and on
        the realistic stack when it is verified (its motor lag adds modes)."""
        if self.constraints.min_decay_rate_per_s is None:
            return ()
        if self.stack != "realistic" and "realistic" in self.verify_stacks:
            return (self.stack, "realistic")
        return (self.stack,)

    @property
    def saturation_limit(self) -> float | None:
        """The rotor-saturation constraint in force (None on the ideal stack)."""
        c = self.constraints.max_rotor_saturation_fraction
        return None if self.stack == "ideal" else (0.01 if c is None else c)


def spec_as_now(stored: Any) -> Any:
    """A stored spec (``spec.json``, parsed) as this version reads it: the entries added
    since it was written at their defaults (each default leaves the search as it was
    before the entry existed); one that does not validate is returned as stored.

    Parameters
    ----------
    stored : Any
        The parsed JSON of a ``spec.json``.
    """
    try:
        return DesignSpec.model_validate(stored).model_dump(mode="json")
    except (ValidationError, TypeError):
        return stored


def base_layers(spec: DesignSpec) -> tuple[dict[str, Any], set[str]]:
    """The raw base config (``spec.base`` with the overrides) and the paths set explicitly."""
    data, explicit = read_layers(spec.base)
    return apply_overrides(data, list(spec.overrides), explicit), explicit


def _set_elements(value: Any, elements: list[list[int]] | None, x: float, key: str) -> Any:
    if elements is None:
        return x
    out = np.array(value, dtype=float)
    for e in elements:
        if len(e) != out.ndim or any(i >= n for i, n in zip(e, out.shape, strict=False)):
            raise ConfigError(f"variable {key!r}: element {e} is not in its shape "
                              f"{list(out.shape)}")
        out[tuple(e)] = x
        if out.ndim == 2 and len(e) == 2 and out.shape[0] == out.shape[1]:
            out[e[1], e[0]] = x           # a symmetric matrix stays symmetric
    return out.tolist()


def perturbed(value: Any, u: UncertaintySpec, r: np.ndarray) -> Any:
    """``value`` (a number, vector or matrix) perturbed as ``u`` says by the uniform numbers
    ``r`` in [0, 1) (one per element, in order; a square matrix is symmetrized)."""
    v = np.asarray(value, dtype=float)
    if v.size > r.size:
        raise ConfigError(f"uncertainty {u.key!r}: an entry of at most {r.size} numbers, "
                          f"got {v.size}")
    if u.relative is not None:
        w = v * (1.0 + u.relative * (2.0 * r[: v.size].reshape(v.shape) - 1.0))
    else:
        w = v + float(u.absolute or 0.0) * (2.0 * r[: v.size].reshape(v.shape) - 1.0)
    if v.ndim == 2 and v.shape[0] == v.shape[1]:
        w = 0.5 * (w + w.T)               # a symmetric matrix stays symmetric
    return w.tolist() if v.ndim else float(w)


def scenario_draws(spec: DesignSpec, holdout: bool = False) -> list[dict[str, Any]]:
    """The scenarios' draws: per scenario its noise seed and a uniform number in [0, 1) for
    each element of each uncertain entry (the search's and the held-out scenarios are two
    independent streams of the spec's seed).

    Parameters
    ----------
    spec : DesignSpec
        The design (its seed, scenario counts and uncertain entries).
    holdout : bool
        The held-out scenarios instead of the search's.
    """
    n = spec.holdout_scenarios if holdout else spec.scenarios
    rng = np.random.default_rng([spec.seed, 1 if holdout else 0])
    return [{"seed": int(rng.integers(0, 2**31 - 1)),
             "u": [rng.random(9) for _ in spec.uncertainty]} for _ in range(n)]


def nominal_config(spec: DesignSpec,
                   layers: tuple[dict[str, Any], set[str]] | None = None) -> AphiConfig:
    """The configuration the candidates start from: the base with the overrides, on the
    spec's stack, with the task's model settings (its experiment's, where the user set
    none)."""
    from aphi.config.stacks import with_stack
    from aphi.design.tasks import TASKS

    data, explicit = base_layers(spec) if layers is None else layers
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cfg = config_from_dict(copy.deepcopy(data), set(explicit))
            return TASKS[spec.task].settings.resolve(with_stack(cfg, spec.stack))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


def in_scenario(spec: DesignSpec, cfg: AphiConfig, draw: dict[str, Any]) -> None:
    """Put ``cfg`` (changed in place) into one scenario: its uncertain entries perturbed by
    the draw and the draw's noise seed.

    Parameters
    ----------
    spec : DesignSpec
        The design (its uncertain entries).
    cfg : AphiConfig
        A candidate's or a reference design's configuration.
    draw : dict
        One scenario's draws (:func:`scenario_draws`).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for u, r in zip(spec.uncertainty, draw["u"], strict=True):
            set_path(cfg, u.key, perturbed(get_path(cfg, u.key), u, r))
        set_path(cfg, "seed", int(draw["seed"]))


def candidate_config(spec: DesignSpec, params: dict[str, float],
                     draw: dict[str, Any] | None = None,
                     nominal: AphiConfig | None = None) -> AphiConfig:
    """The validated config of a candidate (``params``: variable name -> value) in one
    scenario (``draw``, from :func:`scenario_draws`: its uncertain entries perturbed and its
    noise seed; None: the nominal model), from ``nominal`` (:func:`nominal_config`, built
    when None). The variables are set as the user's (explicit) entries.

    Parameters
    ----------
    spec : DesignSpec
        The design (its variables and uncertainty).
    params : dict
        The candidate's variables (name -> value).
    draw : dict or None
        One scenario's draws; None: the nominal model and seed.
    nominal : AphiConfig or None
        The configuration to start from (copied, not changed).
    """
    cfg = (nominal_config(spec) if nominal is None else nominal).model_copy(deep=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            for v in spec.variable:
                cur = np.asarray(get_path(cfg, v.key)).tolist()
                set_path(cfg, v.key, _set_elements(cur, v.elements, float(params[v.name]),
                                                   v.key), explicit=True)
            if draw is not None:
                in_scenario(spec, cfg, draw)
            cfg.check_actuators()
            cfg.check_controller()
        except (ValueError, ValidationError) as exc:
            raise ConfigError(str(exc)) from None
    return cfg
