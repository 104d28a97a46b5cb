"""Experiment ``controllers``: IDA-PBC and INDI toward one target impedance (beyond the paper).

Both controllers are given the target of ``[idapbc]`` (``N``, ``K_p``, ``K_bar_R``; the thrust
is IDA-PBC's in both) and fly the same cases: the hover-push pair of :mod:`hover_push` (the
identified ``N``, roll and pitch, and the settling time), INDI's filter cut-off, the ceiling
slide of :mod:`ceiling` (contact loss, the normal force's mean and spread) and, on the rotor
model, the motor time constant and the controller's motor model off by the hover-push
mismatch ratios. IDA-PBC flies with its configured motor-lag compensation and, on the rotor
model, with none, so that the comparison with INDI (which has no such compensation,
:mod:`aphi.control.indi`) is like for like. No claim of passivity is made for INDI.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig
from aphi.experiments import hover_push as hp
from aphi.experiments.ceiling import scenario as cs
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.sim.simulator import simulate_batches

__all__ = ["case_configs", "ceiling_comparison", "controller_label", "hover_comparison",
           "run_controllers", "with_law"]

HOVER_LABELS = ("idapbc", "idapbc_none", "indi")
"""The controllers of the hover-push comparison (each a top-level entry of the metrics: a row
of :func:`hover_push.scan_cases`); ``idapbc_none`` only on the rotor model with a compensation."""
KEY_METRICS = tuple(f"{case}_{k}" for case in ("small", "big") for k in (
    "identified_N_relative_error", "identified_N_roll_relative_error", "settling_time_s",
    "energy_balance_residual"))
"""What ``aphi reproduce`` compares between the stacks, per controller."""
AXES = ("", "_roll")
"""Suffixes of the pitch and roll identified-N errors of a scan row."""


def with_law(cfg: AphiConfig, law: str, method: str | None = None,
             cutoff_hz: float | None = None) -> AphiConfig:
    """A copy of ``cfg`` flown by ``law`` (``idapbc`` or ``indi``); ``method``: IDA-PBC's
    motor-lag compensation (None: as configured; INDI always flies without one);
    ``cutoff_hz``: INDI's filter cut-off (None: as configured).

    Parameters
    ----------
    cfg : AphiConfig
        The configuration to copy.
    law : str
        ``idapbc`` or ``indi``.
    method : str or None
        IDA-PBC's ``actuator_compensation.method`` (with the rotor model on).
    cutoff_hz : float or None
        INDI's ``control.indi.filter_cutoff_hz``.
    """
    c = cfg.model_copy(deep=True)
    _set_law(c, law, method, cutoff_hz)
    return c


def _set_law(c: AphiConfig, law: str, method: str | None, cutoff_hz: float | None) -> None:
    """:func:`with_law` on ``c`` itself."""
    set_path(c, "control.law", law)
    if law == "indi":
        set_path(c, "actuator_compensation.method", "none")
        if cutoff_hz is not None:
            set_path(c, "control.indi.filter_cutoff_hz", cutoff_hz)
    elif method is not None:
        set_path(c, "actuator_compensation.method", method)


def _variants(cfg: AphiConfig) -> list[dict[str, Any]]:
    """The controllers compared: IDA-PBC as configured, IDA-PBC without lag compensation (on
    the rotor model, where it has one), INDI."""
    out: list[dict[str, Any]] = [{"law": "idapbc", "method": None}]
    if cfg.vehicle.rotors.enabled and cfg.actuator_compensation.method != "none":
        out.append({"law": "idapbc", "method": "none"})
    out.append({"law": "indi", "method": None})
    return out


def controller_label(point: dict[str, Any]) -> str:
    """The name of a compared controller (``idapbc``, ``idapbc_<method>``, ``indi``) from a
    point or scan row with its ``law`` and IDA-PBC's ``method`` (None: as configured).

    Parameters
    ----------
    point : dict
        A scan point or row (``law``, ``method``).
    """
    if point["law"] == "indi":
        return "indi"
    return "idapbc" if point["method"] is None else f"idapbc_{point['method']}"


def _fly(c: AphiConfig, point: dict[str, Any]) -> None:
    """A scan point on ``c`` (in place): its controller, and its motor lag where given."""
    if "tau_motor_s" in point:
        hp.set_motor_lag(c, {"tau_motor_s": point["tau_motor_s"],
                              "method": c.actuator_compensation.method})
    if "tau_ratio" in point:
        set_path(c, "actuator_compensation.tau_up_s",
                 point["tau_ratio"] * c.vehicle.rotors.tau_motor_s)
        set_path(c, "actuator_compensation.tau_down_s",
                 point["tau_ratio"] * c.vehicle.rotors.tau_down_s)
    _set_law(c, point["law"], point.get("method"), point.get("cutoff_hz"))


def case_configs(cfg: AphiConfig) -> dict[str, AphiConfig]:
    """The hover-push cases flown by each controller, ``{law}-{case}`` (the loops the stability
    check linearizes before the run)."""
    out = {}
    for point in _variants(cfg):
        for name, c in hp.case_configs(cfg).items():
            _fly(c, point)
            out[f"{controller_label(point)}-{name}"] = c
    return out


def hover_comparison(cfg: AphiConfig) -> dict[str, dict[str, Any]]:
    """Each controller on the hover-push cases: a row of :func:`hover_push.scan_cases` each (the
    identified ``N`` errors, settling times, energy residual, status)."""
    points = _variants(cfg)
    rows = hp.scan_cases(cfg, points, _fly, predict=True)
    return {controller_label(p): r for p, r in zip(points, rows, strict=True)}


def _n_error(row: dict[str, Any]) -> float | None:
    """The largest identified-N error of a row (both cases, roll and pitch); None if a case
    did not fly through."""
    errs = []
    for case in ("small", "big"):
        for ax in AXES:
            e = row.get(f"{case}_identified_N{ax}_relative_error")
            if e is None:
                return None
            errs.append(float(e))
    return max(errs)


def ceiling_comparison(cfg: AphiConfig) -> dict[str, dict[str, Any]]:
    """Each controller on the ceiling slide's two cases (built-in physics): the contact
    metrics of :func:`aphi.experiments.ceiling.scenario.ceiling_metrics` or the status."""
    cfgs, keys = [], []
    for point in _variants(cfg):
        for name, c in cs.case_configs(cfg).items():
            _fly(c, point)
            cfgs.append(c)
            keys.append((controller_label(point), name))
    logs = simulate_batches(cfgs, [cs.ceiling_scenario(c) for c in cfgs])
    out: dict[str, dict[str, Any]] = {}
    for (label, name), c, log in zip(keys, cfgs, logs, strict=True):
        r: dict[str, Any] = {"status": log.status}
        if log.status == "ok":
            m = cs.ceiling_metrics(c, log)
            r |= {k: m.get(k) for k in ("contact_loss_fraction", "n_contact_losses",
                                        "normal_force_mean_N", "normal_force_std_N",
                                        "max_penetration_m", "slide_completed")}
        out.setdefault(label, {})[name] = r
    return out


def _fmt(v: float | None) -> str:
    return "diverged" if v is None else f"{100 * v:.1f} %"


def _claims(cfg: AphiConfig, m: dict[str, Any]) -> list[Claim]:
    tol = cfg.experiments.hover_push.N_tolerance
    out = []
    hover = {k: m[k] for k in HOVER_LABELS if k in m}
    for label, who in (("idapbc", "IDA-PBC (as configured)"), ("indi", "INDI")):
        e = _n_error(hover[label])
        out.append(Claim(
            f"{who} holds the commanded N within {100 * tol:g} % (both cases, roll and pitch)",
            "Sec. 4.4 (the paper's claim for IDA-PBC; for INDI the same target)",
            f"largest identified-N error {_fmt(e)}", bool(e is not None and e <= tol)))
    cut = m["cutoff_scan"]
    errs = [_n_error(r) for r in cut]
    ok = [e for e in errs if e is not None]
    text = ", ".join(f"{r['cutoff_hz']:g} Hz {_fmt(e)}" for r, e in zip(cut, errs, strict=True))
    out.append(Claim(
        "INDI's inertia error falls as its filter's cut-off rises (the increment sees the "
        "external torque through the filter's lag)", "beyond the paper", text,
        None if len(ok) < 2 else bool(all(b <= a for a, b in itertools.pairwise(ok)))))
    if "lag_scan" in m:
        out.extend(_lag_claims(m["lag_scan"], tol))
    if "mismatch_scan" in m:
        rows = m["mismatch_scan"]
        bad = [r for r in rows if _n_error(r) is None]
        worst = max((e for r in rows if (e := _n_error(r)) is not None), default=None)
        out.append(Claim(
            "INDI flies every point of the motor-model mismatch scan (no case diverges)",
            "beyond the paper",
            f"{len(rows) - len(bad)} of {len(rows)} points flew through, largest N error "
            f"{_fmt(worst)}", not bad))
    if "ceiling" in m:
        c = m["ceiling"]
        rows = []
        fine: bool | None = True
        for case in ("small", "big"):
            a, b = c["idapbc"][case], c["indi"][case]
            if a["status"] != "ok" or b["status"] != "ok":
                fine = None
                rows.append(f"{case}: IDA-PBC {a['status']}, INDI {b['status']}")
                continue
            la, lb = a["contact_loss_fraction"], b["contact_loss_fraction"]
            rows.append(f"{case}: IDA-PBC {100 * la:.1f} %, INDI {100 * lb:.1f} %")
            if fine is not None and lb > la + 0.01:
                fine = False
        out.append(Claim(
            "On the ceiling slide INDI's contact loss is at most 1 point above IDA-PBC's "
            "(both cases)", "Sec. 4.5 (the paper's task)",
            "; ".join(rows) + ("" if fine is not None else " (a case diverged: not compared)"),
            fine))
    return out


def _lag_claims(rows: list[dict[str, Any]], tol: float) -> list[Claim]:
    by: dict[str, dict[float, float | None]] = {}
    for r in rows:
        by.setdefault(controller_label(r), {})[r["tau_motor_s"]] = _n_error(r)
    taus = sorted({r["tau_motor_s"] for r in rows})
    indi, none = by.get("indi", {}), by.get("idapbc_none", {})
    comp = next((v for k, v in by.items() if k not in ("indi", "idapbc_none")), {})

    def line(d: dict[float, float | None]) -> str:
        return ", ".join(f"{1e3 * t:g} ms {_fmt(d.get(t))}" for t in taus)

    def compare(a: dict[float, float | None], b: dict[float, float | None]) -> bool | None:
        pairs = [(x, y) for t in taus
                 if (x := a.get(t)) is not None and (y := b.get(t)) is not None]
        return None if not pairs else all(x <= y for x, y in pairs)

    out = [Claim(
        "On the rotor model INDI holds N at least as close as IDA-PBC without lag "
        "compensation, at every motor time constant", "beyond the paper",
        f"INDI: {line(indi)}; IDA-PBC without compensation: {line(none)} (points where one "
        "diverged are not compared)", compare(indi, none))]
    if comp:
        out.append(Claim(
            "On the rotor model IDA-PBC with its lag compensation holds N closer than INDI at "
            "every motor time constant (INDI's attitude loop has the motors' bandwidth)",
            "beyond the paper",
            f"IDA-PBC compensated: {line(comp)}; INDI: {line(indi)} (points where one "
            "diverged are not compared)", compare(comp, indi)))
    within = [t for t in taus if (e := indi.get(t)) is not None and e <= tol]
    out.append(Claim(
        f"INDI holds N within {100 * tol:g} % on the rotor model at some motor time constant "
        "of the scan", "beyond the paper",
        f"within at {', '.join(f'{1e3 * t:g} ms' for t in within) or 'none'}", bool(within)))
    return out


@register("controllers", "IDA-PBC and INDI toward one target impedance",
          "beyond the paper (Sec. 4.4-4.5 cases)", KEY_METRICS, hp.SETTINGS, cases=case_configs,
          preflight=hp.preflight)
def run_controllers(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    cc = cfg.experiments.controllers
    progress("hover-push cases", 0.0)
    metrics: dict[str, Any] = dict(hover_comparison(cfg))
    progress("INDI filter scan", 0.2)
    pts = [{"law": "indi", "method": None, "cutoff_hz": f} for f in cc.indi_cutoff_scan_hz]
    metrics["cutoff_scan"] = hp.scan_cases(cfg, pts, _fly)
    if cfg.vehicle.rotors.enabled:
        progress("motor lag scan", 0.4)
        pts = [{**v, "tau_motor_s": t} for t in cc.motor_lag_scan_s for v in _variants(cfg)]
        metrics["lag_scan"] = hp.scan_cases(cfg, pts, _fly)
        progress("motor model mismatch", 0.6)
        pts = [{"law": "indi", "method": None, "tau_ratio": r}
               for r in cfg.experiments.hover_push.tau_mismatch_scan]
        metrics["mismatch_scan"] = hp.scan_cases(cfg, pts, _fly)
    if cc.ceiling:
        progress("ceiling slide", 0.8)
        metrics["ceiling"] = ceiling_comparison(cfg)
    claims = _claims(cfg, metrics)
    figures = [_figure(cfg, metrics, out_dir)]
    return ExperimentResult("controllers", metrics, claims, figures,
                            summary=_summary(metrics))


def _summary(m: dict[str, Any]) -> str:
    parts = [f"{k}: N error {_fmt(_n_error(m[k]))}" for k in HOVER_LABELS if k in m]
    return "hover-push, largest identified-N error: " + "; ".join(parts)


def _figure(cfg: AphiConfig, m: dict[str, Any], out_dir: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2 if "lag_scan" in m else 1, figsize=(10 if "lag_scan" in m
                                                                       else 5.5, 3.6),
                             squeeze=False)
    ax = axes[0, 0]
    xs = [r["cutoff_hz"] for r in m["cutoff_scan"]]
    ys = [_n_error(r) for r in m["cutoff_scan"]]
    ax.plot([x for x, y in zip(xs, ys, strict=True) if y is not None],
            [100 * y for y in ys if y is not None], "o-", label="INDI")
    e = _n_error(m["idapbc"])
    if e is not None:
        ax.axhline(100 * e, color="k", ls="--", label="IDA-PBC")
    ax.set_xscale("log")
    ax.set_xlabel("INDI filter cut-off (Hz)")
    ax.set_ylabel("largest identified-N error (%)")
    ax.set_title("Hover-push: INDI's filter")
    ax.legend()
    if "lag_scan" in m:
        ax = axes[0, 1]
        series: dict[str, list[tuple[float, float]]] = {}
        for r in m["lag_scan"]:
            err = _n_error(r)
            if err is not None:
                series.setdefault(controller_label(r), []).append(
                    (1e3 * r["tau_motor_s"], 100 * err))
        for label, pts in series.items():
            ax.plot(*zip(*pts, strict=True), "o-", label=label)
        ax.axhline(100 * cfg.experiments.hover_push.N_tolerance, color="grey", ls=":")
        ax.set_xlabel("motor time constant (ms)")
        ax.set_ylabel("largest identified-N error (%)")
        ax.set_title("Rotor model: motor lag")
        ax.legend()
    fig.tight_layout()
    name = "controllers_inertia_error.png"
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    return name
