"""Experiment ``faults``: a table of sensor, actuator and environment faults, each flown in
hover-push and in the ceiling slide, against the same flight without the fault.

Faults (``experiments.faults`` sets their times and sizes; each is an ordinary config entry,
usable in any experiment): the F/T sensor ``stuck``, a ``nan`` burst, a ``dropout``,
``saturation`` and a ``bias_jump`` (``sensing.ft_faults``), each with the monitor's fallback to
the wrench observer (``sensing.ft_fallback``) and, on the ceiling, also without it; one rotor
losing 30 % effectiveness and one rotor stuck at its speed (``vehicle.rotors.faults``, on the
rotor model), each with the rotor-effectiveness estimation
(``actuator_compensation.effectiveness_estimation``) and without it; a motion-capture dropout
with the UKF (``sensing.mocap.dropout_windows_s``, on the estimated state); and, on the
ceiling, the ceiling vanishing mid-slide (``contact.removed_at_s``).

Per run: survived (the run completed with roll and pitch below 0.5 rad and, on the ceiling,
the slide completed), the peak roll/pitch and position deviation from the fault-free run
after the fault starts, the time to recover (from the fault's end until roll/pitch and
position stay within the bands of the fault-free run), the number of non-finite inputs
applied (the loop stops a vehicle before applying one, so this counts what reached the
actuators), the fallback's transitions and time on the observer, and on the ceiling the
contact-loss fraction and the normal-force error during the fault.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig, FtFaultConfig, RotorFaultConfig
from aphi.config.stacks import with_stack
from aphi.experiments import ceiling as ceiling_exp
from aphi.experiments import hover_push as hover_exp
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.experiments.settings import ExperimentSettings, ModelSetting, Requirement
from aphi.sim.log import SimLog
from aphi.sim.simulator import Scenario, check_run_size, simulate_batches

__all__ = ["FT_FAULTS", "SETTINGS", "fault_cases", "run_faults"]

SETTINGS = ExperimentSettings(
    "faults", "faults",
    model=(ModelSetting("sensing.wrench_source", "wrench_source"),),
    per_case=(("sensing.ft_faults", "experiments.faults"),
              ("vehicle.rotors.faults", "experiments.faults"),
              ("contact.removed_at_s", "experiments.faults"),
              ("sensing.mocap.dropout_windows_s", "experiments.faults")),
    requires=(Requirement("physics", "builtin", "runs on the built-in physics only"),),
)

FT_FAULTS = ("stuck", "nan", "dropout", "saturation", "bias_jump")
ATTITUDE_LIMIT_RAD = 0.5
LOG_EVERY = 2
"""The runs log every second control step (2 ms at 1 kHz): 26 flights' logs in memory."""
COMPARISON = ("(no fallback)", "(no estimation)")
"""Suffixes of the runs without the defined fallback (shown for comparison)."""
INFEASIBLE = {
    "rotor_stuck": ("a rotor frozen at its speed leaves three rotors for thrust, roll, pitch "
                    "and yaw; the effectiveness estimate cannot describe a rotor that ignores "
                    "its command, and the allocation keeps commanding it"),
}
"""Faults expected not to be survived, with the reason (reported when they are not)."""


def _ft(kind: str, start: float, e: Any) -> FtFaultConfig:
    return FtFaultConfig(kind=kind, start_s=start, duration_s=e.fault_duration_s,
                         level_N=e.saturation_level_N, level_Nm=e.saturation_level_Nm,
                         bias=np.asarray(e.bias_jump))


def fault_cases(cfg: AphiConfig, task: str) -> dict[str, tuple[AphiConfig, Scenario]]:
    """``{name: (config, scenario)}`` of the fault table for ``task`` (``hover-push`` or
    ``ceiling``), the fault-free runs (named ``none ...``: ideal, with the fallback, on the
    rotor model, on the estimated state, and on the rotor model with the effectiveness
    estimation) included."""
    base = SETTINGS.resolve(cfg)
    e = base.experiments.faults
    if task == "hover-push":
        ideal = hover_exp.case_configs(base)["small"]
        start = e.hover_fault_start_s
    else:
        ideal = ceiling_exp.case_configs(base)["big"]
        start = e.ceiling_fault_start_s

    def scen(c: AphiConfig) -> Scenario:
        sc = hover_exp.scenario(c) if task == "hover-push" else ceiling_exp.ceiling_scenario(c)
        sc.log_every = LOG_EVERY
        return sc

    with_fb = ideal.model_copy(deep=True)
    set_path(with_fb, "sensing.ft_fallback.enabled", True)
    rotors = with_stack(ideal, "realistic")
    set_path(rotors, "sensing.state_source", "true")
    estimated = ideal.model_copy(deep=True)
    set_path(estimated, "sensing.state_source", "estimated")
    out: dict[str, tuple[AphiConfig, Scenario]] = {
        "none": (ideal, scen(ideal)),
        "none (fallback on)": (with_fb, scen(with_fb)),
        "none (rotor model)": (rotors, scen(rotors)),
        "none (estimated state)": (estimated, scen(estimated)),
    }
    variants = [("", with_fb)] + ([(" (no fallback)", ideal)] if task == "ceiling" else [])
    for kind in FT_FAULTS:
        for suffix, c0 in variants:
            c = c0.model_copy(deep=True)
            set_path(c, "sensing.ft_faults", [_ft(kind, start, e)])
            out[f"ft_{kind}{suffix}"] = (c, scen(c))
    for name, fault in (
        ("rotor_loss", RotorFaultConfig(rotor=e.rotor, start_s=start, duration_s=1e3,
                                        effectiveness=e.rotor_effectiveness)),
        ("rotor_stuck", RotorFaultConfig(rotor=e.rotor, start_s=start, duration_s=1e3,
                                         stuck=True)),
    ):
        for suffix, estimate in (("", True), (" (no estimation)", False)):
            c = rotors.model_copy(deep=True)
            set_path(c, "vehicle.rotors.faults", [fault])
            set_path(c, "actuator_compensation.effectiveness_estimation", estimate)
            out[name + suffix] = (c, scen(c))
    healthy = rotors.model_copy(deep=True)      # the rotor faults' settings, with no fault
    set_path(healthy, "actuator_compensation.effectiveness_estimation", True)
    out["none (effectiveness estimation)"] = (healthy, scen(healthy))
    c = estimated.model_copy(deep=True)
    set_path(c, "sensing.mocap.dropout_windows_s", [(start, start + e.mocap_dropout_s)])
    out["mocap_dropout"] = (c, scen(c))
    if task == "ceiling":
        c = with_fb.model_copy(deep=True)
        set_path(c, "contact.removed_at_s", start)
        out["contact_loss"] = (c, scen(c))
    return out


def _reference(name: str) -> str:
    """The fault-free run a fault is compared with."""
    if name.startswith("rotor"):
        return "none (rotor model)"
    if name.startswith("mocap"):
        return "none (estimated state)"
    if name.endswith("(no fallback)"):
        return "none"
    return "none (fallback on)" if name.startswith(("ft_", "contact")) else "none"


def _metrics(cfg: AphiConfig, task: str, name: str, log: SimLog, ref: SimLog,
             start: float, end: float) -> dict[str, Any]:
    e = cfg.experiments.faults
    n = min(len(log), len(ref))
    t = log.t[:n]
    after = t >= start
    d_att = np.abs(log["eta"][:n, :2] - ref["eta"][:n, :2]).max(axis=1)
    d_pos = np.linalg.norm(log["p"][:n] - ref["p"][:n], axis=1)
    completed = log.status == "ok"
    att_ok = bool(np.abs(log["eta"][:, :2]).max() < ATTITUDE_LIMIT_RAD)
    out: dict[str, Any] = {
        "status": log.status,
        "peak_attitude_deviation_rad": float(d_att[after].max()) if after.any() else None,
        "peak_position_deviation_m": float(d_pos[after].max()) if after.any() else None,
        "nonfinite_inputs_applied": int(np.sum(~np.isfinite(log["u"]))
                                        + np.sum(~np.isfinite(log["u_actual"]))),
        "fallback_transitions": int(np.nanmax(log["ft_fallback_transitions"])),
        "time_on_observer_s": (float(np.nansum(log["wrench_fallback"]) * (t[1] - t[0]))
                               if np.any(np.isfinite(log["wrench_fallback"])) else None),
    }
    inside = (d_att < e.recover_band_rad) & (d_pos < e.recover_band_m)
    late = t >= end
    bad = np.nonzero(late & ~inside)[0]
    if not completed or not late.any():
        out["time_to_recover_s"] = None
    elif bad.size == 0:
        out["time_to_recover_s"] = 0.0
    elif bad[-1] == n - 1:
        out["time_to_recover_s"] = None                     # still outside at the end
    else:
        out["time_to_recover_s"] = float(t[bad[-1] + 1] - end)
    survived = completed and att_ok
    if task == "ceiling":
        m = ceiling_exp.ceiling_metrics(cfg, log)
        out["slide_completed"] = m["slide_completed"]
        survived = survived and bool(m["slide_completed"])
        w = (t >= start) & (t < end)
        if w.any():
            c = log["penetration"][:n][w] > 0.0
            out["contact_loss_fraction_during_fault"] = float(1.0 - c.mean())
            fn, fr = log["f_normal"][:n][w], ref["f_normal"][:n][w]
            out["normal_force_error_during_fault_N"] = float(np.abs(fn.mean() - fr.mean()))
    out["survived"] = bool(survived)
    return out


EFFECTIVENESS_BAND = 0.03
"""How close (absolute) the effectiveness estimate must stay to the truth."""


def _estimate_window(cfg: AphiConfig, task: str, log: SimLog) -> tuple[float, float]:
    """Where the estimate is judged: the ceiling from the first touch to the end of the
    slide (in contact), hover-push the whole run (the push included)."""
    if task == "ceiling":
        touch = np.nonzero(log["penetration"] > 0.0)[0]
        t0 = float(log.t[touch[0]]) if touch.size else math.inf
        return t0, ceiling_exp.phases(cfg)["slide_end"]
    return 0.0, float(log.t[-1]) if len(log) else 0.0


def effectiveness_metrics(cfg: AphiConfig, task: str, log: SimLog,
                          fault: tuple[int, float, float] | None) -> dict[str, Any]:
    """How the rotor-effectiveness estimate did: the largest error of the healthy rotors'
    estimate (from 1) in the judged window (:func:`_estimate_window`; after the fault's start
    with a fault) and, with ``fault = (rotor, start_s, effectiveness)``, the time from the
    fault's start until the faulted rotor's estimate stays within
    :data:`EFFECTIVENESS_BAND` of the truth to the window's end (None if it never does) and
    its error at the window's end. None where the run ended before the window."""
    t0, t1 = _estimate_window(cfg, task, log)
    t, est = log.t, log["rotor_effectiveness"]
    truth = np.ones(4)
    start = t0
    if fault is not None:
        truth[fault[0]] = fault[2]
        start = max(t0, fault[1])
    w = (t >= start) & (t <= t1)
    ended_early = log.status != "ok" or not w.any()
    healthy = [i for i in range(4) if fault is None or i != fault[0]]
    out: dict[str, Any] = {
        "estimate_window_s": [start, t1],
        "healthy_estimate_error_max": (None if ended_early else
                                       float(np.abs(est[w][:, healthy] - 1.0).max())),
    }
    if fault is None:
        return out
    out["faulted_estimate_settle_s"] = out["faulted_estimate_error_final"] = None
    if ended_early:
        return out
    err = np.abs(est[w, fault[0]] - fault[2])
    out["faulted_estimate_error_final"] = float(err[-1])
    bad = np.nonzero(err > EFFECTIVENESS_BAND)[0]
    if bad.size == 0:
        out["faulted_estimate_settle_s"] = float(t[w][0] - fault[1])
    elif bad[-1] < err.size - 1:
        out["faulted_estimate_settle_s"] = float(t[w][bad[-1] + 1] - fault[1])
    return out


KEEP = ("ft_stuck", "ft_nan", "contact_loss")
"""Logs kept for the figure and the run folder (the others are reduced to their metrics)."""


def _run_task(cfg: AphiConfig, task: str) -> tuple[dict[str, dict[str, Any]], dict[str, SimLog],
                                                  dict[str, Any]]:
    """The fault table's metrics, the logs kept, and the effectiveness metrics of the
    fault-free run with the estimation."""
    cases = fault_cases(cfg, task)
    names = list(cases)                       # the fault-free references come first
    runs = simulate_batches([cases[n][0] for n in names], [cases[n][1] for n in names],
                            raise_on_failure=False)
    e = cfg.experiments.faults
    start = e.hover_fault_start_s if task == "hover-push" else e.ceiling_fault_start_s
    out: dict[str, dict[str, Any]] = {}
    kept: dict[str, SimLog] = {}
    healthy: dict[str, Any] = {}
    for n, log in zip(names, runs, strict=True):
        if n == "none (effectiveness estimation)":
            healthy = {"status": log.status} | effectiveness_metrics(cases[n][0], task, log,
                                                                     None)
            continue
        if n.startswith("none"):
            kept[n] = log.copy()          # not a view: it would keep its group alive
            continue
        c = cases[n][0]
        dur = (e.mocap_dropout_s if n.startswith("mocap") else
               0.0 if n.startswith(("rotor", "contact")) else e.fault_duration_s)
        out[n] = _metrics(c, task, n, log, kept[_reference(n)], start, start + dur)
        if n == "rotor_loss":
            out[n] |= effectiveness_metrics(c, task, log,
                                            (e.rotor, start, e.rotor_effectiveness))
        if not out[n]["survived"] and n in INFEASIBLE:
            out[n]["infeasible"] = INFEASIBLE[n]
        if n in KEEP:
            kept[n] = log.copy()          # not a view: it would keep its group alive
    return out, kept, healthy


def _figure(logs: dict[str, dict[str, SimLog]], out_dir: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex="col")
    for j, task in enumerate(("hover-push", "ceiling")):
        lg = logs[task]
        for n in ("none (fallback on)", *KEEP):
            if n in lg:
                axes[0, j].plot(lg[n].t, lg[n]["eta"][:, 1], lw=0.9, label=n)
                axes[1, j].plot(lg[n].t, lg[n]["w_ctrl"][:, 2], lw=0.9, label=n)
        axes[0, j].set_title(task)
        axes[0, j].set_ylabel("pitch (rad)")
        axes[1, j].set_ylabel("controller's f_z (N, world)")
        axes[1, j].set_xlabel("time (s)")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle("F/T faults with the fallback to the wrench observer")
    fig.tight_layout()
    name = "faults.png"
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    return name


CONTACT_LOSS_BOUND = 0.02
"""The contact the ceiling slide may lose during an F/T fault (a fraction of the fault)."""


def contact_fallback_claim(ce: dict[str, Any]) -> Claim | None:
    """The claim that the observer fallback keeps the ceiling slide in contact through the F/T
    faults, from the ceiling rows of the table (None without a measured row). It is **not
    tested** when the slide also kept contact without the fallback in every fault: then the
    faults do not threaten contact and the fallback's part is not shown."""
    keep = [n for n in (f"ft_{k}" for k in FT_FAULTS)
            if (ce.get(n) or {}).get("contact_loss_fraction_during_fault") is not None]
    if not keep:
        return None
    worst = max(ce[n]["contact_loss_fraction_during_fault"] for n in keep)
    ferr = max(ce[n]["normal_force_error_during_fault_N"] for n in keep)
    nofb = {n: (ce.get(f"{n} (no fallback)") or {}).get("contact_loss_fraction_during_fault")
            for n in keep}
    measured = (f"worst contact loss during an F/T fault {worst:.1%} with the fallback "
                "(without: " + ", ".join(f"{k[3:]} {'—' if v is None else f'{v:.1%}'}"
                                         for k, v in nofb.items())
                + f"); mean normal force within {ferr:.3f} N of the fault-free slide")
    statement = "F/T faults with the observer fallback keep the ceiling slide in contact"
    paper = "fault tolerance (not in the paper)"
    if not any(v is not None and v > CONTACT_LOSS_BOUND for v in nofb.values()):
        return Claim(statement, paper,
                     "not tested: without the fallback the slide kept contact too (at most "
                     f"{CONTACT_LOSS_BOUND:.0%} lost in every fault), so these faults do not "
                     "threaten contact and the fallback's part in keeping it is not shown; "
                     + measured, None)
    return Claim(statement, paper, measured, bool(worst <= CONTACT_LOSS_BOUND))


def _effectiveness_claim(task: str, rows: dict[str, dict[str, Any]], cfg: AphiConfig
                         ) -> Claim:
    """The estimate survives contact: healthy rotors within the band of 1 with no fault and
    with one, the faulted rotor within the band of the truth once settled, to the window's
    end (the slide's on the ceiling)."""
    e = SETTINGS.resolve(cfg).experiments.faults
    where = "in contact, to the end of the slide" if task == "ceiling" else "to the end"
    statement = (f"[{task}] the rotor-effectiveness estimate holds {where}: healthy rotors "
                 f"within {EFFECTIVENESS_BAND:.0%} of 1 with no fault and with a "
                 f"{1 - e.rotor_effectiveness:.0%} loss, the faulted rotor within "
                 f"{EFFECTIVENESS_BAND:.0%} of {e.rotor_effectiveness:g} once settled")
    paper = "actuator faults (not in the paper)"
    h, f = rows["no fault"], rows["rotor_loss"]
    values = (h["healthy_estimate_error_max"], f["healthy_estimate_error_max"])
    why = [n for n, r in (("no fault", h), ("rotor_loss", f)) if r["status"] != "ok"]
    if why:
        return Claim(statement, paper, "run ended early: " + ", ".join(why), False)
    if any(v is None for v in values):
        return Claim(statement, paper, "not tested: no sample in the judged window (on the "
                     "ceiling: the tool never touched before the end of the slide)", None)
    settle = f["faulted_estimate_settle_s"]
    measured = (f"healthy rotors' largest error {values[0]:.1%} (no fault), {values[1]:.1%} "
                "(with the fault); " + (
                    "the faulted rotor's estimate never stays within the band" if settle is None
                    else f"the faulted rotor's within the band from {settle:.2f} s after the "
                    "fault"))
    return Claim(statement, paper, measured,
                 settle is not None and max(values) <= EFFECTIVENESS_BAND)


def preflight(cfg: AphiConfig) -> None:
    """Every fault of the table acts inside its run (it starts before the end and lasts at
    least one sample of what it acts on): otherwise it would be "survived" untested."""
    e = cfg.experiments.faults
    for task, key in (("hover-push", "hover_fault_start_s"),
                      ("ceiling", "ceiling_fault_start_s")):
        for name, (c, sc) in fault_cases(cfg, task).items():
            c.check_actuators()
            try:
                check_run_size([c], [sc])
            except ValueError as exc:
                raise ValueError(f"experiments.faults ({task}, fault {name!r}; "
                                 f"{key} = {getattr(e, key):g} s, fault_duration_s = "
                                 f"{e.fault_duration_s:g} s, mocap_dropout_s = "
                                 f"{e.mocap_dropout_s:g} s): {exc}") from None


@register("faults", "Fault injection: sensors, rotors, motion capture, contact loss",
          "robustness (not in the paper)", settings=SETTINGS, preflight=preflight)
def run_faults(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    metrics: dict[str, Any] = {}
    logs: dict[str, dict[str, SimLog]] = {}
    estimate: dict[str, dict[str, Any]] = {}
    for j, task in enumerate(("hover-push", "ceiling")):
        progress(task, 0.05 + 0.45 * j)
        metrics[task], logs[task], healthy = _run_task(cfg, task)
        estimate[task] = {
            "no fault": healthy,
            "rotor_loss": {k: metrics[task]["rotor_loss"][k] for k in (
                "status", "estimate_window_s", "healthy_estimate_error_max",
                "faulted_estimate_settle_s", "faulted_estimate_error_final")},
        }
    progress("figure", 0.95)
    figures = [_figure(logs, out_dir)]
    claims: list[Claim] = []
    for task, rows in metrics.items():
        # the rows without the defined fallback are comparisons, not part of the claim
        table = {n: r for n, r in rows.items() if not n.endswith(COMPARISON)}
        lost = [n for n, r in table.items() if not r["survived"] and "infeasible" not in r]
        shown = [n for n, r in table.items() if not r["survived"] and "infeasible" in r]
        claims.append(Claim(
            f"[{task}] every fault of the table is survived with its fallback, except those "
            "shown infeasible",
            "fault tolerance (not in the paper)",
            f"{sum(r['survived'] for r in table.values())}/{len(table)} survived"
            + (f"; not survived: {', '.join(lost)}" if lost else "")
            + (f"; infeasible: {', '.join(shown)}" if shown else ""), not lost))
        nf = sum(r["nonfinite_inputs_applied"] for r in rows.values())
        claims.append(Claim(f"[{task}] no non-finite input ever reaches the actuators",
                            "nothing lost, nothing silent", f"{nf} non-finite inputs applied",
                            nf == 0))
    contact = contact_fallback_claim(metrics["ceiling"])
    if contact is not None:
        claims.append(contact)
    for task, rows in estimate.items():
        claims.append(_effectiveness_claim(task, rows, cfg))
    metrics["effectiveness_estimate"] = estimate
    out_logs = []
    for task, lg in logs.items():
        for n in ("none (fallback on)", "ft_stuck", "ft_nan"):
            f = f"log_{task}_{n.replace(' ', '_').replace('(', '').replace(')', '')}.parquet"
            lg[n].to_parquet(out_dir / f)
            out_logs.append(f)
    n_ok = sum(r["survived"] for task in logs for r in metrics[task].values())
    n_all = sum(len(metrics[task]) for task in logs)
    progress("done", 1.0)
    return ExperimentResult("faults", metrics=metrics, claims=claims, figures=figures,
                            logs=out_logs, summary=f"{n_ok}/{n_all} faulted runs survived")
