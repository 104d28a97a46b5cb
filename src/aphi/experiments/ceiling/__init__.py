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
transitions), ``normal_force_mean_N``, ``normal_force_std_N``, ``normal_force_min_N`` (the
smallest normal force) and ``normal_force_p1_N`` (its 1st percentile, the force kept over 99 %
of the slide: the margin against lift-off), ``z_std_m``, ``roll_std_rad``,
``pitch_std_rad``; plus the F/T sensor's view of the normal force, and where the tool tip
went while it should not have moved (``press_tip_drift_m`` over the static press,
``slide_lateral_excursion_m`` across the slide, ``slide_yaw_max_rad``). With the paper's
tracker, both cases are run again with the tracker's contact-torque feed-forward, unfiltered in
both engines and low-passed at ``scan_feedforward_time_constant_s`` (``feedforward``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig
from aphi.experiments.ceiling.cross_check import cross_check
from aphi.experiments.ceiling.report import (
    MIN_CONTACT_LOSS,
    _animation,
    _compensation_claim,
    _contact_claim,
    _corner_claim,
    _engines_claim,
    _figures,
    _geometry_claim,
    _num,
)
from aphi.experiments.ceiling.scans import (
    _mujoco_cases,
    _mujoco_installed,
    _scan_configs,
    compensation_comparison,
    condition_scan,
    feedforward_comparison,
    run_cases,
    seed_spread,
)
from aphi.experiments.ceiling.scenario import (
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
from aphi.sim.simulator import check_run_size

__all__ = [
    "CONTACT_METRICS",
    "KEY_METRICS",
    "MIN_CONTACT_LOSS",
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
