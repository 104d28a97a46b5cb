"""Experiment ``ceiling``: sliding a rigid tool along an uneven ceiling (paper Sec. 4.5, Fig. 8).

Scenario (one per case, everything equal but ``N``): the vehicle starts with its tool tip
``approach_below_m`` under the flat part of the ceiling, rises to the contact height while the
pressing force ramps up, settles, slides along ``x`` at ``slide_speed_mps`` across the dent and
the bulge (a scripted reference in place of the paper's joystick), then releases the pressing
force and descends. The tracker has integral action on ``x, y`` (``tracker_K_i_pos``) as the
pilot's stand-in: the contact torque at the tool's lever arm would otherwise leave a steady
position error of tens of centimetres with the paper's PD tracker.

Pressing: a **force term in u_o** (the tracker adds ``press_force_N`` to its vertical thrust
demand), with the tracker's ``z`` set point at the contact height of the flat ceiling; while in
contact the ``z`` loop then acts as a soft spring (``m K_p,z`` = 13 N/m) around that height, so
the normal force is ``press_force_N`` on the flat part and changes by only ``m K_p,z`` times
the dent depth or bulge height along the profile.

Metrics per case, over the sliding phase: ``slide_completed`` (the tip got past the dent and
the bulge), ``contact_loss_fraction`` (time without contact
after the first touch over the sliding time), ``n_contact_losses`` (contact -> no contact
transitions), ``normal_force_mean_N``, ``normal_force_std_N``, ``z_std_m``, ``roll_std_rad``,
``pitch_std_rad``; plus the F/T sensor's view of the normal force, and where the tool tip
went while it should not have moved (``press_tip_drift_m`` over the static press,
``slide_lateral_excursion_m`` across the slide, ``slide_yaw_max_rad``). With the paper's
tracker, both cases are run again with the tracker's contact-torque feed-forward, unfiltered in
both engines and low-passed at ``scan_feedforward_time_constant_s`` (``feedforward``).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.explicit import explicit_paths, mark_explicit, set_path
from aphi.config.loader import apply_overrides, config_from_dict
from aphi.config.models import AphiConfig
from aphi.experiments.ceiling_cross_check import cross_check, diverged_metrics
from aphi.experiments.ceiling_scenario import (
    CONTACT_METRICS,
    SETTINGS,
    case_configs,
    ceiling_metrics,
    ceiling_scenario,
    phases,
    press_and_slide_geometry,
    tool_tip,
)
from aphi.experiments.metrics import percent_text as _pct
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.report.animation3d import render_or_note
from aphi.sim.log import SimLog
from aphi.sim.simulator import check_run_size, simulate_batch, simulate_batches

__all__ = [
    "CONTACT_METRICS",
    "SETTINGS",
    "case_configs",
    "ceiling_metrics",
    "ceiling_scenario",
    "compensation_comparison",
    "feedforward_comparison",
    "phases",
    "preflight",
    "press_and_slide_geometry",
    "run_ceiling",
    "seed_spread",
    "tool_tip",
]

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


def _figures(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path, tag: str = ""
             ) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = cfg.experiments.ceiling
    s = e.surface
    colors = {"small": "#d4a017", "big": "#7b2d8b"}
    ph = phases(cfg)
    r = cfg.vehicle.tool.tip_body_m
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for name, log in logs.items():
        n = float(getattr(e, f"N_{name}")[0, 0])
        lab = f"{name} (N_xx = {n:g})"
        axes[0, 0].plot(log.t, log["f_normal"], color=colors[name], lw=1.0, label=lab)
        axes[1, 0].plot(log.t, log["p"][:, 2], color=colors[name], lw=1.0, label=lab)
        axes[0, 1].plot(log.t, log["eta"][:, 0], color=colors[name], lw=1.0, label=lab)
        axes[1, 1].plot(log.t, log["eta"][:, 1], color=colors[name], lw=1.0, label=lab)
    log0 = next(iter(logs.values()))
    tip_x = log0["p_d"][:, 0] + r[0]
    for feature, c, w in (("dent", s.dent_center_m, s.dent_width_m),
                          ("bulge", s.bulge_center_m, s.bulge_width_m)):
        if w <= 0:
            continue
        ts = np.interp([c - w / 2, c + w / 2], tip_x[log0.t >= ph["slide_start"]],
                       log0.t[log0.t >= ph["slide_start"]])
        for ax in axes.ravel():
            ax.axvspan(ts[0], ts[1], color="0.92" if feature == "dent" else "#e8f0fb", zorder=0)
        axes[0, 0].text(ts.mean(), 0.0, feature, ha="center", va="bottom", fontsize=8)
    for ax, lab in zip(axes.ravel(), ("normal contact force (N)", "roll (rad)", "z_q (m, NED)",
                                      "pitch (rad)"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        for tt in (ph["slide_start"], ph["slide_end"]):
            ax.axvline(tt, color="k", ls="--", lw=0.7)
    axes[1, 0].invert_yaxis()
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].set_xlabel("time (s)")
    axes[1, 1].set_xlabel("time (s)")
    fig.suptitle("Sliding on an uneven ceiling: small vs big desired inertia N "
                 f"({cfg.physics} physics)")
    fig.tight_layout()
    f1 = f"ceiling{tag}.png"
    fig.savefig(out_dir / f1, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(12, 3.6))
    prof = s.profile()
    ax.fill_between(prof[:, 0], prof[:, 1], prof[:, 1].min() - 0.05, color="0.8",
                    label="ceiling")
    ax.plot(prof[:, 0], prof[:, 1], color="k", lw=1.0)
    for name, log in logs.items():
        tip = tool_tip(cfg, log)
        ax.plot(tip[:, 0], tip[:, 2], color=colors[name], lw=1.0, label=f"tool tip ({name})")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m, NED: up is negative)")
    ax.invert_yaxis()
    ax.set_ylim(prof[:, 1].max() + 0.06, prof[:, 1].min() - 0.04)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("Side view: tool-tip path against the ceiling profile")
    fig.tight_layout()
    f2 = f"ceiling_side_view{tag}.png"
    fig.savefig(out_dir / f2, dpi=110)
    plt.close(fig)
    return [f1, f2]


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


PRESS_DRIFT_BOUND_M = 0.01
"""A press that moves the tool tip less than this (horizontally, over the static press) is
called static."""
LATERAL_BOUND_M = 0.03
"""A slide whose tip stays within this distance across its direction keeps its line."""
ENGINE_LOSS_BOUND = 0.10
"""The two engines agree on a case when their contact-loss fractions differ by at most this."""


def _geometry_claim(label: str, paper: str, engines: dict[str, dict[str, Any]]) -> Claim:
    """The press is static and the slide keeps its line, for every case of every engine."""
    st = (f"[{label}] The press is static (tool tip within {100 * PRESS_DRIFT_BOUND_M:.0f} cm) "
          f"and the slide keeps its line (within {100 * LATERAL_BOUND_M:.0f} cm across)")
    parts, holds, tested = [], True, True
    for engine, cases in engines.items():
        for name in ("small", "big"):
            c = cases[name]
            d, y = c.get("press_tip_drift_m"), c.get("slide_lateral_excursion_m")
            if c.get("status", "ok") != "ok" or d is None or y is None:
                tested = False
                parts.append(f"{engine} {name}: not measured ({c.get('status', 'no slide')})")
                continue
            parts.append(f"{engine} {name}: press {100 * d:.2f} cm, across {100 * y:.2f} cm, "
                         f"yaw {c['slide_yaw_max_rad']:.3f} rad")
            holds &= d <= PRESS_DRIFT_BOUND_M and y <= LATERAL_BOUND_M
    measured = "; ".join(parts)
    if not holds:                       # a measured case already breaks a bound
        return Claim(st, paper, measured, False)
    if not tested:
        return Claim(st, paper, "not tested: a case diverged or did not slide; " + measured,
                     None)
    return Claim(st, paper, measured, True)


def _engines_claim(label: str, b: dict[str, Any], m: dict[str, Any],
                   spread: dict[str, Any] | None = None) -> Claim:
    """The engines' contact loss per case within :data:`ENGINE_LOSS_BOUND`; with ``spread``
    (:func:`seed_spread`) the built-in range over seeds and each engine's press drift are
    reported beside it."""
    st = (f"[{label}] The built-in contact model and MuJoCo agree on the contact loss of each "
          f"case (within {100 * ENGINE_LOSS_BOUND:.0f} points)")
    paper = "consistency check of the simulation (not a claim of the paper)"
    parts, holds = [], True
    for name in ("small", "big"):
        lb, lm = b[name].get("contact_loss_fraction"), m[name].get("contact_loss_fraction")
        if lb is None or lm is None:
            why = b[name].get("status") if lb is None else m[name].get("status")
            return Claim(st, paper, f"not tested: the {name}-N case has no contact loss in one "
                         f"engine ({why})", None)
        text = f"{name}: built-in {_pct(lb)}, MuJoCo {_pct(lm)}"
        sp = (spread or {}).get(name)
        if sp and sp["contact_loss_min"] is not None and len(sp["seeds"]) > 1:
            text += (f" (built-in over {len(sp['seeds'])} seeds {_pct(sp['contact_loss_min'])}"
                     f" to {_pct(sp['contact_loss_max'])})")
        if spread is not None:
            db, dm = b[name].get("press_tip_drift_m"), m[name].get("press_tip_drift_m")
            if db is not None and dm is not None:
                text += f", press drift {100 * db:.0f} vs {100 * dm:.0f} cm"
        parts.append(text)
        holds &= abs(lb - lm) <= ENGINE_LOSS_BOUND
    return Claim(st, paper, "; ".join(parts), bool(holds))


def _first_touch(cfg: AphiConfig, log: SimLog) -> float | None:
    touched = np.nonzero(log["penetration"] > 0.0)[0]
    return float(log.t[touched[0]]) if touched.size else None


def _mujoco_installed() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def preflight(cfg: AphiConfig) -> None:
    """Build both cases, their scenarios and the condition scan's, and check the MuJoCo
    backend's requirements and the log sizes."""
    cases = list(case_configs(cfg).values())
    scen = [ceiling_scenario(c) for c in cases]
    check_run_size(cases, scen)
    for c in cases:
        if c.sensing.wrench_source == "ft_sensor":
            c.check_ft_rates()
        if c.physics == "mujoco" or (cfg.experiments.ceiling.cross_check
                                     and _mujoco_installed()):
            from aphi.sim.mujoco_backend import check_mujoco_config

            check_mujoco_config(c)
    if cfg.physics == "builtin":
        scan, _ = _scan_configs(cfg)
        check_run_size(scan, [ceiling_scenario(c) for c in scan])
        n = cfg.experiments.ceiling.seed_spread_runs
        if n > 1:
            check_run_size(cases * n, scen * n)
        for c in scan:
            if c.sensing.wrench_source == "ft_sensor":
                c.check_ft_rates()


KEY_METRICS = ("slide_completed", "contact_loss_fraction", "n_contact_losses",
               "normal_force_mean_N", "normal_force_std_N", "z_std_m", "roll_std_rad",
               "pitch_std_rad", "estimate_position_rmse_m", "estimate_attitude_rmse_rad",
               "estimate_mean_nees", "rotor_saturation_fraction")


MIN_CONTACT_LOSS = 0.005
"""A contact comparison is judged only when the small-N case lost contact more than this
fraction of the slide (otherwise neither case shows the effect)."""


def _num(v: float | None, f: str = ".2f") -> str:
    return "not measured" if v is None else format(v, f)


def _contact_claim(statement: str, paper: str, s: dict[str, Any], b: dict[str, Any],
                   where: str) -> Claim:
    measured = (f"contact lost {_pct(s['contact_loss_fraction'])} of the slide "
                f"({s['n_contact_losses']} lift-offs) with small N vs "
                f"{_pct(b['contact_loss_fraction'])} ({b['n_contact_losses']}) with big N; "
                f"normal force std {_num(s['normal_force_std_N'])} vs "
                f"{_num(b['normal_force_std_N'])} N ({where})")
    for name, c in (("small", s), ("big", b)):
        if c.get("status", "ok") != "ok":
            return Claim(statement, paper, f"not tested: the {name}-N case diverged at "
                         f"{c.get('stopped_at_s', 0.0):.2f} s ({c['status']}); {measured}", None)
    if s["contact_loss_fraction"] is None or b["contact_loss_fraction"] is None:
        why = (s.get("not_measured") or b.get("not_measured") or {}).get(
            "contact_loss_fraction", "")
        return Claim(statement, paper, f"not tested: {why}; {measured}", None)
    if s["contact_loss_fraction"] <= MIN_CONTACT_LOSS:
        return Claim(statement, paper,
                     f"not tested: the small-N case lost contact only "
                     f"{_pct(s['contact_loss_fraction'])} of the slide (at most "
                     f"{_pct(MIN_CONTACT_LOSS)}), so neither case shows the loss a bigger N "
                     f"should prevent; {measured}", None)
    holds = bool(s["slide_completed"] and b["slide_completed"]
                 and b["contact_loss_fraction"] <= s["contact_loss_fraction"]
                 and b["normal_force_std_N"] < s["normal_force_std_N"])
    stuck = [n for n, c in (("small", s), ("big", b)) if not c["slide_completed"]]
    if stuck:
        measured += (f"; the {' and '.join(stuck)}-N slide did not cross the ceiling's "
                     "features (not completed)")
    return Claim(statement, paper, measured, holds)


CORNER_BOUND = 3.0
"""The compensated command's largest jump at a reference corner, as a multiple of its
neighbours', below which there is no one-step spike."""


def _corner_claim(method: str, cases: dict[str, Any], blended: dict[str, Any]) -> Claim:
    """No one-step spike of the compensated command at the reference's corners: judged on
    the reference with blended corners (:data:`CORNER_BLEND_S`); with the paper's reference
    the law's own jump (``omega_des``) is shown beside the command's."""
    st = (f"[rotors, compensation {method}] No one-step spike of the compensated command at "
          f"the reference's corners (largest jump within {CORNER_BOUND:g}x its neighbours', "
          f"corners blended over {CORNER_BLEND_S:g} s)")
    paper = "actuator compensation (not in the paper)"
    bad = [f"{n} N {c['status']} at {c['stopped_at_s']:.2f} s" for n, c in blended.items()
           if c.get("status") != "ok"]
    if bad:
        return Claim(st, paper, "not tested: " + "; ".join(bad), None)
    vals = {n: c.get("corner_jump_ratio") for n, c in blended.items()}
    if any(v is None for v in vals.values()):
        missing = [n for n, v in vals.items() if v is None]
        return Claim(st, paper, "not tested: no corner inside the run of "
                     + ", ".join(missing), None)
    paper_ref = "; ".join(
        f"{n} N command {_num(c.get('corner_jump_ratio'))}x, law "
        f"{_num(c.get('corner_law_jump_ratio'))}x" if c.get("status") == "ok"
        else f"{n} N diverged" for n, c in cases.items())
    return Claim(st, paper, "; ".join(f"{n} N: {v:.2f}x" for n, v in vals.items())
                 + f" (the paper's piecewise-linear reference: {paper_ref}, the law steps "
                 "with the reference's velocity)", max(vals.values()) <= CORNER_BOUND)


def _compensation_claim(method: str, cases: dict[str, Any]) -> Claim:
    """The contact claim on the motors with one compensation. A case that diverged is not a
    contact finding (the controller failed, whatever the contact did): the comparison is
    then "not tested", with where and how it diverged."""
    st = (f"[rotors, compensation {method}] A bigger N keeps contact better and the force "
          "steadier")
    paper = "Sec. 4.5, Fig. 8 (on the motors, with this compensation)"
    s, b = cases["small"], cases["big"]
    for name, c, other in (("big", b, s), ("small", s, b)):
        if c.get("status") != "ok":
            return Claim(st, paper, f"not tested: the {name}-N case diverged at "
                         f"{c['stopped_at_s']:.2f} s (first touch {c.get('first_touch_s')} s): "
                         f"{c['status']}; the other lost contact "
                         f"{_pct(other.get('contact_loss_fraction'))} of the slide", None)
    return _contact_claim(st, paper, s, b, f"built-in physics, {method}")


@register("ceiling", "Sliding on an uneven ceiling", "Sec. 4.5, Fig. 8", KEY_METRICS,
          SETTINGS, preflight, cases=case_configs)
def run_ceiling(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    progress(f"both cases ({cfg.physics})", 0.05)
    logs = run_cases(cfg)
    metrics: dict[str, Any] = {}
    cases = case_configs(cfg)
    for name, log in logs.items():
        metrics[name] = ceiling_metrics(cases[name], log)
        log.to_parquet(out_dir / f"log_{name}.parquet")
    metrics["physics"] = cfg.physics
    figures = _figures(cfg, logs, out_dir)
    figures.append(_animation(cfg, logs, out_dir, progress))
    shown, notes = render_or_note(
        logs, out_dir / f"ceiling{'' if cfg.physics == 'builtin' else '_' + cfg.physics}_3d.webp",
        cfg, ceiling=cfg.experiments.ceiling.surface.profile(), force="f_contact",
        frame_s=0.2, view=(120.0, 8.0, 2.2), title=f"ceiling ({cfg.physics} physics)",
        progress=lambda f: progress("3D animation", 0.2 + 0.02 * f))
    figures += shown
    log_names = list(logs)
    if cfg.physics == "mujoco":
        for name, log in logs.items():
            notes += [f"MuJoCo ({name}): {w}" for w in log.warnings]
    del logs                                # written and drawn: free them before the scans
    if cfg.physics == "builtin" and cfg.vehicle.rotors.enabled:
        progress("actuator compensation", 0.2)
        metrics["compensation"], metrics["compensation_blended_reference"] = (
            compensation_comparison(cfg))
    ff_on = bool(cfg.tracker.contact_torque_feedforward)
    if cfg.physics == "builtin" and not ff_on:
        progress("contact-torque feed-forward", 0.25)
        metrics["feedforward"] = feedforward_comparison(
            cfg, cfg.experiments.ceiling.cross_check and _mujoco_installed())
    if cfg.physics == "builtin":
        progress("condition scan", 0.3)
        metrics["condition_scan"] = condition_scan(cfg)
        if cfg.experiments.ceiling.seed_spread_runs > 1:
            progress("seed spread", 0.35)
            metrics["seed_spread"] = seed_spread(cfg)
        if cfg.experiments.ceiling.cross_check:
            if not _mujoco_installed():
                notes.append("MuJoCo is not installed: no cross-check")
            else:
                progress("MuJoCo cross-check", 0.6)
                mj_cfg = cfg.model_copy(deep=True)
                set_path(mj_cfg, "physics", "mujoco")
                mj_cases = case_configs(mj_cfg)
                mj_logs, metrics["mujoco"] = _mujoco_cases(mj_cases)
                if len(mj_logs) == len(mj_cases):
                    figures += _figures(mj_cfg, mj_logs, out_dir, "_mujoco")
                for name, m in metrics["mujoco"].items():
                    if m.get("status", "ok") != "ok":
                        notes.append(f"MuJoCo ({name}) diverged at {m['stopped_at_s']:.2f} s: "
                                     f"{m['status']}; its comparisons are not tested")
                for name, log in mj_logs.items():
                    notes += [f"MuJoCo ({name}): {w}" for w in log.warnings]
                del mj_logs
                progress("engine cross-check table", 0.8)
                metrics["cross_check"] = cross_check(
                    cfg, {n: metrics[n] for n in ("small", "big")}, metrics["mujoco"])
    progress("figures", 0.95)
    progress("done", 1.0)
    s, b = metrics["small"], metrics["big"]
    claims = [_contact_claim(
        "A bigger desired inertia N keeps contact better while sliding (fewer losses, steadier "
        "contact force)",
        "Sec. 4.5, Fig. 8: 'the system with a bigger desired inertia preserves its contact with "
        "the ceiling much better'", s, b, f"{cfg.physics} physics")]
    osc_measured = (f"std over the slide, small vs big: z {_num(s['z_std_m'], '.4f')} vs "
                    f"{_num(b['z_std_m'], '.4f')} m, roll {_num(s['roll_std_rad'], '.4f')} vs "
                    f"{_num(b['roll_std_rad'], '.4f')} rad, pitch "
                    f"{_num(s['pitch_std_rad'], '.4f')} vs {_num(b['pitch_std_rad'], '.4f')} "
                    "rad")
    if s["z_std_m"] is None or b["z_std_m"] is None:
        osc: bool | None = None
        osc_measured = "not tested: no contact during the slide; " + osc_measured
    else:
        osc = bool(b["z_std_m"] <= s["z_std_m"] and b["roll_std_rad"] <= s["roll_std_rad"]
                   and b["pitch_std_rad"] <= s["pitch_std_rad"])
    claims.append(Claim(
        "A bigger N gives fewer oscillations in z, roll and pitch",
        "Sec. 4.5: 'a smaller desired inertia ... causes more oscillations for the system along "
        "the z_W axis and also around its rotational axes'", osc_measured, osc))
    tracker = "tracker with the contact-torque feed-forward" if ff_on else "paper's tracker"
    main: dict[str, dict[str, Any]] = {cfg.physics: {"small": s, "big": b}}
    if metrics.get("mujoco"):
        main["mujoco"] = metrics["mujoco"]
    claims.append(_geometry_claim(
        tracker, "consistency check of the experiment (not a claim of the paper): the static "
        "press of Fig. 8 (a) and the slide (b)-(f)", main))
    ff = metrics.get("feedforward")
    if ff:
        claims.append(_geometry_claim(
            "tracker with the contact-torque feed-forward", "consistency check of the "
            "experiment (not a claim of the paper): the static press and the slide",
            {k: ff[k] for k in ("builtin", "mujoco") if k in ff}))
        claims.append(_contact_claim(
            "[contact-torque feed-forward, press static] A bigger N keeps contact better and "
            "the force steadier", "Sec. 4.5, Fig. 8 (with the press static)",
            ff["builtin"]["small"], ff["builtin"]["big"], "built-in physics, feed-forward"))
        if "mujoco" in ff:
            claims.append(_contact_claim(
                "[contact-torque feed-forward, MuJoCo] A bigger N keeps contact better and "
                "the force steadier", "Sec. 4.5, Fig. 8 (with the press static, MuJoCo)",
                ff["mujoco"]["small"], ff["mujoco"]["big"], "MuJoCo, feed-forward"))
            claims.append(_engines_claim("contact-torque feed-forward", ff["builtin"],
                                         ff["mujoco"]))
    scan = metrics.get("condition_scan")
    if scan:
        n_hold = sum(r["big_keeps_contact_better"] is True for r in scan)
        n_tested = sum(r["big_keeps_contact_better"] is not None for r in scan)
        claims[0].measured += f"; holds in {n_hold}/{n_tested} tested conditions of the scan"
    xc = metrics.get("cross_check")
    if xc:
        bad = [f"{r['check']}: {r['quantity']}" for r in xc if r["holds"] is False]
        claims.append(Claim(
            "[engines] The built-in contact model and MuJoCo agree (static press, slide, full "
            "profile, time-step convergence, free flight; table cross_check)",
            "consistency check of the simulation (not a claim of the paper)",
            f"{sum(r['holds'] is True for r in xc)}/{len(xc)} checks hold"
            + (f"; does not hold: {'; '.join(bad)}" if bad else ""),
            None if all(r["holds"] is None for r in xc) else not bad))
    for m, cases in (metrics.get("compensation") or {}).items():
        claims.append(_compensation_claim(m, cases))
        if m != "none":
            claims.append(_corner_claim(m, cases,
                                        metrics["compensation_blended_reference"][m]))
    mj = metrics.get("mujoco")
    if mj:
        claims.append(_engines_claim(tracker, {n: metrics[n] for n in ("small", "big")}, mj,
                                     metrics.get("seed_spread")))
        claims.append(_contact_claim(
            "[MuJoCo cross-check] A bigger N keeps contact better and the force steadier",
            "Sec. 4.5, Fig. 8 (same claim, another physics engine)", mj["small"], mj["big"],
            "MuJoCo"))
    summary = (f"contact loss small {_pct(s['contact_loss_fraction'])} vs big "
               f"{_pct(b['contact_loss_fraction'])}; force std "
               f"{_num(s['normal_force_std_N'])} vs {_num(b['normal_force_std_N'])} N")
    return ExperimentResult("ceiling", metrics=metrics, claims=claims, figures=figures,
                            logs=[f"log_{n}.parquet" for n in log_names], summary=summary,
                            notes=notes)


def _animation(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path,
               progress: Progress) -> str:
    """The animated side view of both cases against the ceiling (``ceiling.gif``)."""
    from aphi.report.animation import side_view_animation

    name = f"ceiling{'' if cfg.physics == 'builtin' else '_' + cfg.physics}.gif"
    side_view_animation(logs, out_dir / name, cfg.vehicle.rotors.arm_m,
                        cfg.vehicle.tool.tip_body_m,
                        ceiling=cfg.experiments.ceiling.surface.profile(), frame_s=0.2,
                        title=f"ceiling: side view (small and big N, {cfg.physics} physics)",
                        progress=lambda f: progress("animation", 0.1 + 0.1 * f))
    return name

