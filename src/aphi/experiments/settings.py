"""How an experiment's own settings meet the model configuration.

Some experiments run the model with values of their own: the ceiling needs a 4 kHz physics
step and the F/T sensor in the loop, the estimation experiment its state noise. Those values
live in the experiment's section (``experiments.ceiling.physics_hz``) and are declared here,
next to the model entry they fill (``rates.physics_hz``), so no experiment assigns model
entries by hand. :meth:`ExperimentSettings.resolve` applies them with one rule:

* the model entry is the experiment's value, **unless the user set the model entry
  explicitly** (:mod:`aphi.config.explicit`): then the user's value is used and the run's
  notes say so;
* if the user set both, to different values, the run is refused (a
  :class:`~aphi.config.loader.ConfigError` naming both);
* entries the experiment sets **per case** (``idapbc.N`` in hover-push and the ceiling: the
  cases differ only in it) cannot be set by the user on the model; the run is refused with a
  message naming the experiment's fields to use instead;
* entries an experiment **requires** (hover-push runs on the built-in physics only) are
  refused when the user set them to anything else.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from aphi.config.explicit import get_path, is_explicit, set_path
from aphi.config.loader import ConfigError
from aphi.config.models import AphiConfig

__all__ = ["ExperimentSettings", "ModelSetting", "Requirement", "inertia_cases"]


@dataclass(frozen=True)
class ModelSetting:
    """The model entry ``path`` runs with the experiment's field ``field``."""

    path: str
    field: str


@dataclass(frozen=True)
class Requirement:
    """The experiment runs only with ``path == value``; ``why`` says why."""

    path: str
    value: Any
    why: str


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))
    return bool(a == b)


def _show(v: Any) -> str:
    return repr(np.asarray(v).tolist()) if isinstance(v, np.ndarray) else repr(v)


@dataclass(frozen=True)
class ExperimentSettings:
    """Declaration of what an experiment sets on the model (see the module docstring)."""

    experiment: str
    """The experiment's name (for messages)."""
    section: str | None = None
    """Its section under ``experiments`` (None: it has none)."""
    model: tuple[ModelSetting, ...] = ()
    per_case: tuple[tuple[str, str], ...] = ()
    """``(model path, the experiment's fields that give it per case)``."""
    requires: tuple[Requirement, ...] = ()

    def check(self, cfg: AphiConfig) -> list[str]:
        """Refuse conflicting explicit settings (:class:`ConfigError`); return the notes of
        the user's settings that replace the experiment's own values."""
        problems, notes = [], []
        for path, where in self.per_case:
            if is_explicit(cfg, path):
                problems.append(f"{path}: {self.experiment} sets it per case from {where}; "
                                f"set those instead")
        for req in self.requires:
            value = get_path(cfg, req.path)
            if not _same(value, req.value) and is_explicit(cfg, req.path):
                problems.append(f"{req.path} = {_show(value)}: {self.experiment} {req.why}")
        for s in self.model:
            field = f"experiments.{self.section}.{s.field}"
            mine, theirs = get_path(cfg, field), get_path(cfg, s.path)
            if not is_explicit(cfg, s.path) or _same(mine, theirs):
                continue
            if is_explicit(cfg, field):
                problems.append(f"{s.path} = {_show(theirs)} and {field} = {_show(mine)} "
                                f"disagree: {self.experiment} runs {s.path} from {field}; "
                                "set one of them")
            else:
                notes.append(f"{s.path} = {_show(theirs)} (your setting) is used instead of "
                             f"the experiment's {_show(mine)} ({field})")
        if problems:
            raise ConfigError(f"{self.experiment}: " + "\n  ".join(problems))
        return notes

    def resolve(self, cfg: AphiConfig) -> AphiConfig:
        """A copy of ``cfg`` with the experiment's values on the model entries the user did
        not set (after :meth:`check`)."""
        self.check(cfg)
        out = cfg.model_copy(deep=True)
        for s in self.model:
            if not is_explicit(cfg, s.path):
                set_path(out, s.path, get_path(cfg, f"experiments.{self.section}.{s.field}"))
        return out


def inertia_cases(base: AphiConfig, N_small: Any, N_big: Any) -> dict[str, AphiConfig]:
    """The two cases of the paper's comparisons (Fig. 7, Fig. 8): ``base`` with
    ``idapbc.N`` set to ``N_small`` and to ``N_big``, everything else equal.

    Parameters
    ----------
    base : AphiConfig
        The model with the experiment's settings applied (copied, not changed).
    N_small, N_big : array_like
        ``N`` of the two cases (kg m^2, 3x3).
    """
    out = {}
    for name, N in (("small", N_small), ("big", N_big)):
        c = base.model_copy(deep=True)
        set_path(c, "idapbc.N", np.array(N))
        out[name] = c
    return out
