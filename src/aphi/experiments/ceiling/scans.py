"""The ceiling slide's scans beyond the two cases: the conditions (stiffness, friction, height
error), the compensation methods, the contact-torque feed-forward, the seeds, and the MuJoCo
cases."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from aphi.config.explicit import explicit_paths, mark_explicit, set_path
from aphi.config.loader import apply_overrides, config_from_dict
from aphi.config.models import AphiConfig
from aphi.experiments.ceiling.cross_check import diverged_metrics
from aphi.experiments.ceiling.scenario import (
    SETTINGS,
    case_configs,
    ceiling_metrics,
    ceiling_scenario,
)
from aphi.sim.log import SimLog
from aphi.sim.simulator import simulate_batch, simulate_batches


def _run_cases(cfgs: list[AphiConfig]) -> list[SimLog]:
    return simulate_batch(cfgs, [ceiling_scenario(c) for c in cfgs])


def _variations(cfg: AphiConfig) -> list[tuple[str, float | str, list[str]]]:
    e = cfg.experiments.ceiling
    out: list[tuple[str, float | str, list[str]]] = [("preset", "", [])]
    out += [("press_force_N", f, [f"experiments.ceiling.press_force_N={f}"])
            for f in e.scan_press_force_N]
    out += [("slide_speed_mps", v, [f"experiments.ceiling.slide_speed_mps={v}"])
            for v in e.scan_speed_mps]
    out += [("contact_stiffness_N_per_m", k, [f"contact.stiffness_N_per_m={k}"])
            for k in e.scan_stiffness_N_per_m]
    out += [("ft_cutoff_hz", fc, [f"sensing.ft_pipeline.lowpass_cutoff_hz={fc}"])
            for fc in e.scan_cutoff_hz]
    kb = np.asarray(cfg.idapbc.K_bar_R)
    for f in e.scan_K_bar_R_factor:
        kk = kb.copy()
        kk[:2, :2] *= f
        out.append(("K_bar_R_factor", f, [f"idapbc.K_bar_R={kk.tolist()}"]))
    out.append(("wrench_source", "true", ["sensing.wrench_source='true'"]))
    return out


def _scan_configs(cfg: AphiConfig) -> tuple[list[AphiConfig], list[tuple[str, Any, str]]]:
    """Both cases of every variation of the condition scan (the variations apply to the
    model this experiment runs on, so they win over the experiment's own settings)."""
    base = SETTINGS.resolve(cfg)
    data = base.model_dump(mode="json")
    explicit = explicit_paths(base)
    cfgs, keys = [], []
    # the experiment's own fields are already on the model: a variation of a model entry
    # (the wrench source) must not read as a conflict with them
    explicit -= {f"experiments.ceiling.{m.field}" for m in SETTINGS.model}
    for param, value, overrides in _variations(base):
        ex = set(explicit)
        varied = config_from_dict(apply_overrides(copy.deepcopy(data), overrides, ex))
        mark_explicit(varied, ex)
        for name, c in case_configs(varied).items():
            cfgs.append(c)
            keys.append((param, value, name))
    return cfgs, keys


def condition_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """Both cases under one-at-a-time variations of the pressing force, sliding speed, contact
    stiffness, F/T filter cut-off, rotational damping and wrench source: where does the
    paper's finding hold, and where not?"""
    cfgs, keys = _scan_configs(cfg)
    logs = simulate_batches(cfgs, [ceiling_scenario(c) for c in cfgs])
    rows: dict[tuple[str, Any], dict[str, Any]] = {}
    for (param, value, name), c, log in zip(keys, cfgs, logs, strict=True):
        row = rows.setdefault((param, value), {"varied": param, "value": value})
        if log.status != "ok":
            row[f"{name}_contact_loss_fraction"] = None
            row[f"{name}_error"] = log.status
            continue
        m = ceiling_metrics(c, log)
        for k in ("slide_completed", "contact_loss_fraction", "n_contact_losses",
                  "normal_force_std_N"):
            row[f"{name}_{k}"] = m[k]
    out = []
    for row in rows.values():
        s, b = row.get("small_contact_loss_fraction"), row.get("big_contact_loss_fraction")
        # None (not tested): a case failed or never touched the ceiling
        row["big_keeps_contact_better"] = None if s is None or b is None else bool(
            b <= s and row["small_slide_completed"] and row["big_slide_completed"]
            and row["big_normal_force_std_N"] < row["small_normal_force_std_N"])
        out.append(row)
    return out


def run_cases(cfg: AphiConfig) -> dict[str, SimLog]:
    """Both cases with the configured physics backend."""
    cases = case_configs(cfg)
    if cfg.physics == "mujoco":
        from aphi.sim.mujoco_backend import simulate_mujoco

        return {name: simulate_mujoco(c, ceiling_scenario(c)) for name, c in cases.items()}
    logs = _run_cases(list(cases.values()))
    return dict(zip(cases, logs, strict=True))


def _mujoco_cases(cases: dict[str, AphiConfig]) -> tuple[dict[str, SimLog],
                                                          dict[str, dict[str, Any]]]:
    """Both cases in MuJoCo: the logs of those that ran through and every case's metrics (a
    diverged case: its status and None metrics, :func:`diverged_metrics`)."""
    from aphi.sim.mujoco_backend import simulate_mujoco
    from aphi.sim.simulator import SimulationError

    logs: dict[str, SimLog] = {}
    metrics: dict[str, dict[str, Any]] = {}
    for name, c in cases.items():
        try:
            logs[name] = simulate_mujoco(c, ceiling_scenario(c))
        except SimulationError as exc:
            stopped = float(exc.log.t[-1]) if exc.log is not None and len(exc.log) else 0.0
            metrics[name] = diverged_metrics(str(exc), stopped)
            continue
        metrics[name] = ceiling_metrics(c, logs[name]) | {"status": "ok"}
    return logs, metrics


CORNER_BLEND_S = 0.05
"""The corner blend (``tracker.reference_blend_s``, s) of the reference the corner check also
flies: the paper's piecewise-linear reference steps its velocity at a corner, and the law
steps with it whatever the compensation does."""


def compensation_comparison(cfg: AphiConfig) -> tuple[dict[str, dict[str, Any]],
                                                      dict[str, dict[str, Any]]]:
    """With the rotor model on: both cases with each actuator compensation of
    ``experiments.hover_push.compensation_scan`` (built-in physics), and the same with the
    reference's corners blended over :data:`CORNER_BLEND_S` (only its status and corner
    figures kept)."""
    cfgs, keys = [], []
    for blend in (None, CORNER_BLEND_S):
        for m in cfg.experiments.hover_push.compensation_scan:
            v = cfg.model_copy(deep=True)
            set_path(v, "actuator_compensation.method", m)
            if blend is not None:
                set_path(v, "tracker.reference_blend_s", blend)
            for name, c in case_configs(v).items():
                cfgs.append(c)
                keys.append((blend, m, name))
    logs = simulate_batches(cfgs, [ceiling_scenario(c) for c in cfgs])
    out: dict[str, dict[str, Any]] = {}
    blended: dict[str, dict[str, Any]] = {}
    for (blend, m, name), c, log in zip(keys, cfgs, logs, strict=True):
        r = _case_result(c, log)
        if blend is None:
            out.setdefault(m, {})[name] = r
        else:
            blended.setdefault(m, {})[name] = {k: r.get(k) for k in (
                "status", "stopped_at_s", "corner_jump_ratio", "corner_law_jump_ratio",
                "contact_loss_fraction")}
    return out, blended


def _case_result(cfg: AphiConfig, log: SimLog) -> dict[str, Any]:
    """A built-in case's metrics with ``status`` "ok", or, if it diverged, its status, where
    it stopped and when it first touched."""
    if log.status == "ok":
        return ceiling_metrics(cfg, log) | {"status": "ok"}
    return {"status": log.status, "stopped_at_s": float(log.t[-1]) if len(log) else 0.0,
            "first_touch_s": _first_touch(cfg, log)}


def _feedforward_config(cfg: AphiConfig, T_rp: float | None) -> AphiConfig:
    """``cfg`` with the contact-torque feed-forward on; ``T_rp``: its roll and pitch low-pass
    time constant (s), None: as configured."""
    v = cfg.model_copy(deep=True)
    set_path(v, "tracker.contact_torque_feedforward", True)
    if T_rp is not None:
        T = np.array(v.tracker.contact_torque_feedforward_time_constant_s, dtype=float)
        T[:2] = T_rp
        set_path(v, "tracker.contact_torque_feedforward_time_constant_s", T)
    return v


def feedforward_comparison(cfg: AphiConfig, mujoco: bool) -> dict[str, Any]:
    """Both cases with the tracker's contact-torque feed-forward on
    (``tracker.contact_torque_feedforward``, :func:`aphi.control.tracker.
    contact_torque_feedforward`), everything else as in ``cfg``: ``{"builtin": {"small": ...,
    "big": ...}, "mujoco": ..., "lowpass": [{"time_constant_s": T, "small": ..., "big": ...},
    ...]}``: MuJoCo when ``mujoco``; ``lowpass``: built-in, with the roll and pitch torque
    low-passed at each ``experiments.ceiling.scan_feedforward_time_constant_s``. A case that
    diverged has its status and no contact metrics."""
    lows = list(cfg.experiments.ceiling.scan_feedforward_time_constant_s)
    variants = [_feedforward_config(cfg, None)] + [_feedforward_config(cfg, T) for T in lows]
    cfgs, keys = [], []
    for j, v in enumerate(variants):
        for name, c in case_configs(v).items():
            cfgs.append(c)
            keys.append((j, name))
    logs = simulate_batches(cfgs, [ceiling_scenario(c) for c in cfgs])
    res: list[dict[str, Any]] = [{} for _ in variants]
    for (j, name), c, log in zip(keys, cfgs, logs, strict=True):
        res[j][name] = _case_result(c, log)
    del logs
    out: dict[str, Any] = {"builtin": res[0],
                           "lowpass": [{"time_constant_s": T} | r
                                       for T, r in zip(lows, res[1:], strict=True)]}
    if mujoco:
        mj = variants[0].model_copy(deep=True)
        set_path(mj, "physics", "mujoco")
        _, out["mujoco"] = _mujoco_cases(case_configs(mj))
    return out


def seed_spread(cfg: AphiConfig) -> dict[str, Any]:
    """Both cases with ``experiments.ceiling.seed_spread_runs`` seeds from ``cfg.seed`` on
    (built-in physics): per case the seeds, each run's contact-loss fraction, press drift and
    lateral excursion (None where it diverged), and their range."""
    n = cfg.experiments.ceiling.seed_spread_runs
    cfgs, keys = [], []
    for j in range(n):
        v = cfg.model_copy(deep=True)
        set_path(v, "seed", (cfg.seed + j) % 2**64)
        for name, c in case_configs(v).items():
            cfgs.append(c)
            keys.append(name)
    logs = simulate_batches(cfgs, [ceiling_scenario(c) for c in cfgs])
    out: dict[str, Any] = {}
    for name, c, log in zip(keys, cfgs, logs, strict=True):
        r = _case_result(c, log)
        e = out.setdefault(name, {"seeds": [], "contact_loss_fraction": [],
                                  "press_tip_drift_m": [], "slide_lateral_excursion_m": []})
        e["seeds"].append(int(c.seed))
        for k in ("contact_loss_fraction", "press_tip_drift_m", "slide_lateral_excursion_m"):
            e[k].append(r.get(k))
    del logs
    for e in out.values():
        got = [v for v in e["contact_loss_fraction"] if v is not None]
        e["contact_loss_min"] = min(got) if got else None
        e["contact_loss_max"] = max(got) if got else None
    return out


def _first_touch(cfg: AphiConfig, log: SimLog) -> float | None:
    touched = np.nonzero(log["penetration"] > 0.0)[0]
    return float(log.t[touched[0]]) if touched.size else None


def _mujoco_installed() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True
