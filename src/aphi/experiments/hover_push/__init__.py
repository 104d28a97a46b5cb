"""Experiment ``hover-push``: shaping the apparent rotational inertia (paper Sec. 4.4, Fig. 7).

Scenario: hover at ``hover_position_world_m`` under the position tracker + IDA-PBC, the true
external wrench fed to the controller; a half-sine push on top of the tool tip (downward, 3 N,
0.3 s by default), which at the tip's lever arm is a roll and pitch torque. Two cases differ
only in ``N``: ``small = diag(0.008, 0.008, 0.0274)``, ``big = diag(0.03, 0.03, 0.0274)``.

Metrics per case: the commanded ``N``, pitch settling time (2 % band, see
:mod:`aphi.experiments.metrics`), settling time of the attitude error ``theta - theta*``,
peak pitch, the largest position error, the apparent inertia/stiffness/damping identified
from the logged response (roll and pitch), and the energy balance of Proposition 2.
A scan over ``K_bar_R`` shows where the paper's settling claim holds: it needs both cases to
be underdamped (``K_bar_R < 2 sqrt(K_p N_small)``); for an overdamped rotational
mass-spring-damper a bigger mass settles *faster*.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from aphi.config.models import AphiConfig
from aphi.experiments.hover_push.cases import (
    NO_PUSH,
    PITCH,
    ROLL,
    SETTINGS,
    case_configs,
    case_metrics,
    preflight,
    push_window,
    scenario,
)
from aphi.experiments.hover_push.report import (
    _animation,
    _claims,
    _compensation_claims,
    _figures,
    _fmt_e,
    _fmt_s,
    _lag_figure,
    _lag_row,
    _robustness_claims,
)
from aphi.experiments.hover_push.scans import (
    authority_scan,
    compensation_comparison,
    damping_scan,
    heavy_vehicle,
    inertia_scan,
    mismatch_scan,
    motor_lag_scan,
    scan_cases,
    set_motor_lag,
    where_methods_hold,
)
from aphi.experiments.registry import ExperimentResult, Progress, register
from aphi.report.animation3d import render_or_note
from aphi.sim.log import SimLog
from aphi.sim.simulator import (
    simulate,
)

__all__ = [
    "KEY_METRICS",
    "PITCH",
    "ROLL",
    "SETTINGS",
    "authority_scan",
    "case_configs",
    "case_metrics",
    "compensation_comparison",
    "damping_scan",
    "heavy_vehicle",
    "inertia_scan",
    "mismatch_scan",
    "motor_lag_scan",
    "preflight",
    "push_window",
    "run_hover_push",
    "scan_cases",
    "scenario",
    "set_motor_lag",
    "where_methods_hold",
]


KEY_METRICS = ("settling_time_s", "attitude_error_settling_time_s", "peak_pitch_rad",
               "identified_N", "identified_N_relative_error", "max_position_error_m",
               "energy_balance_residual", "estimate_position_rmse_m",
               "estimate_attitude_rmse_rad", "estimate_mean_nees", "rotor_saturation_fraction")


@register("hover-push", "Hover and push: shaping the rotational inertia", "Sec. 4.4, Fig. 7",
          KEY_METRICS, SETTINGS, preflight, cases=case_configs)
def run_hover_push(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    cases = case_configs(cfg)
    logs: dict[str, SimLog] = {}
    metrics: dict[str, Any] = {}
    for j, (name, c) in enumerate(cases.items()):

        def case_progress(f: float, j: int = j, name: str = name) -> None:
            progress(name, (j + f) / 3)

        logs[name] = simulate(c, scenario(c), progress=case_progress)
        metrics[name] = case_metrics(c, logs[name])
        logs[name].to_parquet(out_dir / f"log_{name}.parquet")
    window = push_window(cfg)
    notes: list[str] = []
    hp = cfg.experiments.hover_push
    if window is None:
        notes.append(NO_PUSH)
        metrics["damping_scan"] = None
        metrics["not_measured"] = {"damping_scan": NO_PUSH}
    else:
        if window[1] > hp.duration_s:
            notes.append(f"the push ends at {window[1]:g} s, after the end of the run "
                         f"({hp.duration_s:g} s): the response is cut short")
        progress("damping scan", 2 / 3)
        scan = damping_scan(cfg)
        metrics["damping_scan"] = scan
        if cfg.vehicle.rotors.enabled:
            progress("actuator compensation", 0.72)
            comparison = compensation_comparison(cfg)
            metrics["compensation"] = comparison
            progress("motor lag scan", 0.8)
            lag_scan = motor_lag_scan(cfg)
            metrics["motor_lag_scan"] = lag_scan
            progress("model mismatch scan", 0.88)
            metrics["mismatch_scan"] = mismatch_scan(cfg)
            ideal_big = comparison["ideal stack"]["big"].get("settling_time_s")
            metrics["holds_up_to_tau_s"] = where_methods_hold(lag_scan, ideal_big,
                                                              hp.N_tolerance)
            progress("rotor authority", 0.9)
            metrics["authority_scan"] = authority_scan(cfg, lag_scan)
            progress("inertia scan", 0.91)
            metrics["inertia_scan"] = inertia_scan(cfg)
            progress("heavier vehicle", 0.93)
            metrics["heavy_vehicle"] = heavy_vehicle(cfg)
            for m in dict.fromkeys(r["method"] for r in lag_scan):
                notes.append(f"{m}: motor time constant (s) -> big-N pitch settling (s) / N "
                             "error: " + ", ".join(_lag_row(r) for r in lag_scan
                                                   if r["method"] == m))
    progress("figures", 0.95)
    figures = _figures(cfg, logs, out_dir)
    figures.append(_animation(cfg, logs, out_dir, progress))
    shown, missing = render_or_note(
        logs, out_dir / "hover_push_3d.webp", cfg, force="w_tip", frame_s=0.1,
        title="hover-push (push on the tool tip)",
        progress=lambda f: progress("3D animation", 0.95 + 0.04 * f))
    figures += shown
    notes += missing
    if "motor_lag_scan" in metrics:
        figures.append(_lag_figure(cfg, metrics, out_dir))
    progress("done", 1.0)
    claims = _claims(cfg, metrics)
    if "compensation" in metrics:
        claims += _compensation_claims(cfg, metrics)
    if "inertia_scan" in metrics:
        claims += _robustness_claims(cfg, metrics)
    s, b = metrics["small"], metrics["big"]
    if window is None:
        summary = "nothing measured: " + NO_PUSH
    else:
        summary = (f"settling small {_fmt_s(s['settling_time_s'])}, big "
                   f"{_fmt_s(b['settling_time_s'])}; identified N {s['identified_N']:.4f}/"
                   f"{b['identified_N']:.4f}; energy residual {_fmt_e(s, b)}")
    return ExperimentResult(
        name="hover-push", metrics=metrics, claims=claims, figures=figures,
        logs=["log_small.parquet", "log_big.parquet"], summary=summary, notes=notes,
    )
