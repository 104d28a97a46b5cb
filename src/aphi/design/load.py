"""Loading a design spec: the checks that need its configurations (the base, the ends of
every range on every verification stack, whether Remark 1 can hold anywhere in the
variables' box, whether MuJoCo can run the verification), before any work."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from aphi.config.control import remark1_margin
from aphi.config.loader import ConfigError, read_spec
from aphi.config.models import AphiConfig
from aphi.design.spec import (
    DesignSpec,
    _set_elements,
    candidate_config,
    nominal_config,
    scenario_draws,
)

__all__ = ["REMARK1_SAMPLES", "load_design_spec"]


def load_design_spec(path: str | Path) -> DesignSpec:
    """Read and validate a design spec (errors as :class:`ConfigError`, naming the field),
    including its base configuration and the ends of every variable's range.

    Parameters
    ----------
    path : str or Path
        The spec's TOML file.
    """
    p = Path(path)
    spec = read_spec(p, DesignSpec, "design spec")
    try:
        nominal = nominal_config(spec)
        draw = scenario_draws(spec)[0] if spec.uncertainty else None
        press = []
        for end in ("low", "high"):
            point = {v.name: getattr(v, end) for v in spec.variable}
            press.append(candidate_config(spec, point, draw, nominal)
                         .experiments.ceiling.press_force_N)
        least = spec.constraints.min_normal_force_p1_N
        if least is not None and least >= max(press):
            # the slide's mean normal force is the pressing force (statics) and a percentile
            # this low is below the mean
            raise ConfigError(f"constraints.min_normal_force_p1_N ({least:g} N) must be below "
                              f"the pressing force experiments.ceiling.press_force_N "
                              f"({max(press):g} N): no slide keeps 99 % of its normal force "
                              "above its mean")
        from aphi.design.tasks import TASKS

        TASKS[spec.task].check(nominal)
        if spec.constraints.remark1:
            _check_remark1_reachable(spec, nominal)
        from aphi.sim.mujoco_backend import check_mujoco_config

        # every stack of the verification, at both ends of the ranges: a configuration that
        # cannot be built there fails now, not after the search
        # (the spec's own stack was built above)
        for stack in spec.verify_stacks:
            nom = nominal
            if stack != spec.stack:
                on = spec.on_stack(stack)
                try:
                    nom = nominal_config(on)
                    for end in ("low", "high"):
                        candidate_config(on, {v.name: getattr(v, end) for v in spec.variable},
                                         None, nom)
                except ConfigError as exc:
                    raise ConfigError(f"verify_stacks: on the {stack} stack {exc}") from None
            if "mujoco" in spec.verify_engines:
                try:
                    check_mujoco_config(nom)
                except ValueError as exc:
                    raise ConfigError(f"verify_engines: on the {stack} stack {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"invalid design spec {p}: {exc}") from None
    return spec


REMARK1_SAMPLES = 4096
"""Random points of the variables' box (beside its corners) searched for one that satisfies
Remark 1 before a study starts."""

_REMARK1_KEYS = ("idapbc.N", "idapbc.k_d", "idapbc.K_bar_R")


def _check_remark1_reachable(spec: DesignSpec, nominal: AphiConfig) -> None:
    """ConfigError when no point of the variables' box that was tried satisfies Remark 1
    (``K_bar_R - k_d N`` positive definite): its corners (up to 2^12) and
    :data:`REMARK1_SAMPLES` random points, drawn as the sampler draws (log ranges on a log
    scale). Such a study could only return infeasible candidates."""
    ip = nominal.idapbc
    base = {"idapbc.N": np.asarray(ip.N, dtype=float),
            "idapbc.k_d": np.asarray(ip.k_d, dtype=float),
            "idapbc.K_bar_R": np.asarray(ip.K_bar_R, dtype=float)}
    used = [v for v in spec.variable if v.key in _REMARK1_KEYS]
    if not used:                           # every candidate has the nominal gains
        if ip.remark1_margin <= 0.0:
            raise ConfigError(
                "constraints.remark1: the base's gains break Remark 1 (K_bar_R - k_d N is not "
                f"positive definite: margin {ip.remark1_margin:.3g}) and no variable changes "
                "them: every candidate would be infeasible")
        return
    lo = np.array([math.log(v.low) if v.log else v.low for v in used])
    hi = np.array([math.log(v.high) if v.log else v.high for v in used])
    d = len(used)
    corners = (np.array(np.meshgrid(*[[0.0, 1.0]] * d, indexing="ij")).reshape(d, -1).T
               if d <= 12 else np.empty((0, d)))
    unit = np.vstack([corners, np.random.default_rng(spec.seed).random((REMARK1_SAMPLES, d))])
    best = -math.inf
    for u in unit:
        x = lo + u * (hi - lo)
        vals = dict(base)
        for v, xi in zip(used, x, strict=True):
            xv = math.exp(xi) if v.log else float(xi)
            vals[v.key] = np.asarray(_set_elements(vals[v.key].tolist(), v.elements, xv,
                                                   v.key), dtype=float)
        best = max(best, remark1_margin(vals["idapbc.K_bar_R"], float(vals["idapbc.k_d"]),
                                        vals["idapbc.N"]))
        if best > 0.0:
            return
    raise ConfigError(
        "constraints.remark1: no candidate in the variables' ranges satisfies Remark 1 "
        f"(K_bar_R - k_d N positive definite): the largest margin over {len(unit)} points "
        f"of the box (its corners and random points) is {best:.3g}; widen the ranges of "
        f"{[v.name for v in used]} or set constraints.remark1 = false")
