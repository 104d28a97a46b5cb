"""Experiment ``robustness``: the paper's Sec. 2.4 made quantitative, from the shipped sweeps.

Three sweeps (``aphi/sweep/studies/*.toml``, runnable alone with ``aphi sweep``), each figure
setting the simulated metric beside the analytic prediction of :mod:`aphi.control.robustness`:

(a) state noise against ``k_bar_T``: the damping-injection disturbance force (48) has rms
    ``k_T (m_d/m)^2 sigma_v`` at hover (``b~ . n_v`` has the velocity-noise std) and vanishes
    at ``k_bar_T = 0``;
(b) wrench-measurement noise against ``m_d``: the wrench-compensation force (53) has rms
    ``|1 - m_d/m| sigma_f`` and vanishes at ``m_d = m``;
(c) attitude noise through the energy shaping (43): no force at all, a torque bounded by
    ``K_p eta_N``.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.sweep import load_spec, run_sweep
from aphi.sweep.plots import metric_vs_param

__all__ = ["STUDIES", "run_robustness", "study_spec_path"]

STUDIES = ("kT_state_noise", "md_wrench_noise", "es_attitude_noise")


def study_spec_path(name: str) -> Path:
    return Path(str(resources.files("aphi.sweep") / "studies" / f"{name}.toml"))


def _mean_by(rows: list[dict[str, Any]], key: str, metric: str) -> dict[float, float]:
    out: dict[float, list[float]] = {}
    for r in rows:
        if r["status"] == "ok":
            out.setdefault(float(r[key]), []).append(float(r[metric]))
    return {k: float(np.mean(v)) for k, v in sorted(out.items())}


@register("robustness", "Robustness to measurement noise", "Sec. 2.4, eqs. (43)-(55)")
def run_robustness(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    rows: dict[str, list[dict[str, Any]]] = {}
    notes: list[str] = []
    extra: list[str] = []
    if cfg.vehicle.rotors.enabled:
        extra.append("vehicle.rotors.enabled=true")
        notes.append("studies run with the rotor model (vehicle.rotors.enabled)")
    if cfg.sensing.state_source != "true":
        notes.append("the studies analyse the measurement noise (34)/(51) on the true state, "
                     "which the UKF estimate replaces: they run with state_source = 'true'")
    for j, name in enumerate(STUDIES):
        progress(name, j / len(STUDIES))
        spec = load_spec(study_spec_path(name))
        if extra:
            spec = spec.model_copy(update={"overrides": [*spec.overrides, *extra]})
        res = run_sweep(spec, out_dir / name, resume=True)
        rows[name] = res.rows
    m = cfg.vehicle.m
    figures = []
    # (a)
    sigma_v = 0.02
    a = rows["kT_state_noise"]
    metric_vs_param(a, "idapbc.k_bar_T", "rms_di_force_N", out_dir / "a_di_force.png",
                    prediction=lambda k: k * sigma_v,
                    prediction_label="analytic: k_bar_T sigma_v (m_d = m)",
                    title="(a) damping injection under state noise")
    metric_vs_param(a, "idapbc.k_bar_T", "rms_vertical_position_error_m",
                    out_dir / "a_position_error.png",
                    title="(a) vertical position error under state noise")
    # (b)
    sigma_f = 0.5
    b = rows["md_wrench_noise"]
    metric_vs_param(b, "idapbc.m_d", "rms_co_force_N", out_dir / "b_co_force.png",
                    prediction=lambda md: np.abs(1.0 - md / m) * sigma_f,
                    prediction_label="analytic: |1 - m_d/m| sigma_f",
                    title="(b) wrench compensation under wrench-measurement noise")
    metric_vs_param(b, "idapbc.m_d", "rms_vertical_position_error_m",
                    out_dir / "b_position_error.png",
                    title="(b) vertical position error under wrench-measurement noise")
    # (c)
    c = rows["es_attitude_noise"]
    bound = _mean_by(c, "sensing.noise.attitude_rad", "max_Kp_eta_noise_Nm")
    bx, by = np.array(list(bound)), np.array(list(bound.values()))
    metric_vs_param(c, "sensing.noise.attitude_rad", "max_es_torque_Nm",
                    out_dir / "c_es_torque.png",
                    prediction=lambda s: np.interp(s, bx, by),
                    prediction_label="bound: max |K_p eta_N| of the same noise",
                    title="(c) energy shaping under attitude noise: torque only")
    figures += ["a_di_force.png", "a_position_error.png", "b_co_force.png",
                "b_position_error.png", "c_es_torque.png"]
    progress("done", 1.0)

    di = _mean_by(a, "idapbc.k_bar_T", "rms_di_force_N")
    ks = np.array(list(di))
    dv = np.array(list(di.values()))
    pred_a = ks * sigma_v
    err_a = float(np.max(np.abs(dv[ks > 0] - pred_a[ks > 0]) / pred_a[ks > 0]))
    pe = _mean_by(a, "idapbc.k_bar_T", "rms_vertical_position_error_m")
    co = _mean_by(b, "idapbc.m_d", "rms_co_force_N")
    mds = np.array(list(co))
    cv = np.array(list(co.values()))
    pred_b = np.abs(1 - mds / m) * sigma_f
    nz = pred_b > 0
    err_b = float(np.max(np.abs(cv[nz] - pred_b[nz]) / pred_b[nz]))
    es_f = max(float(r["max_es_force_N"]) for r in c if r["status"] == "ok")
    es_ok = all(r["max_es_torque_Nm"] <= r["max_Kp_eta_noise_Nm"] * (1 + 1e-12)
                for r in c if r["status"] == "ok")
    at_m = co.get(m, math.nan)
    claims = [
        Claim("The damping-injection disturbance force vanishes as k_T -> 0",
              "Sec. 2.4.2, eq. (48)",
              f"rms force {dv[0]:.4f} N at k_bar_T = 0, {dv[-1]:.3f} N at {ks[-1]:g}; within "
              f"{100 * err_a:.1f} % of k_bar_T sigma_v; vertical position error "
              f"{1000 * pe[ks[0]]:.2f} mm at 0 vs {1000 * pe[ks[-1]]:.2f} mm at {ks[-1]:g}",
              dv[0] == 0.0 and bool(np.all(np.diff(dv) > 0)) and err_a < 0.15
              and pe[ks[0]] <= pe[ks[-1]]),
        Claim("The wrench-compensation disturbance force vanishes at m_d = m",
              "Sec. 2.4.3, eqs. (53)-(55)",
              f"rms force {at_m:.4f} N at m_d = m, {cv[0]:.3f} N at m_d = {mds[0]:g} and "
              f"{cv[-1]:.3f} N at {mds[-1]:g}; within {100 * err_b:.1f} % of "
              "|1 - m_d/m| sigma_f", at_m == 0.0 and err_b < 0.15),
        Claim("Energy shaping under attitude noise produces a bounded torque only",
              "Sec. 2.4.1, eq. (43)",
              f"largest force part {es_f:.1e} N; torque <= max |K_p eta_N| in every sample: "
              f"{es_ok}", es_f == 0.0 and es_ok),
    ]
    metrics: dict[str, Any] = {
        name: {"samples": len(r), "ok": sum(x["status"] == "ok" for x in r)}
        for name, r in rows.items()}
    metrics["a_rms_di_force_N_by_k_bar_T"] = di
    metrics["a_rms_vertical_position_error_m_by_k_bar_T"] = pe
    metrics["b_rms_co_force_N_by_m_d"] = co
    metrics["c_max_es_torque_Nm_by_noise"] = _mean_by(c, "sensing.noise.attitude_rad",
                                                      "max_es_torque_Nm")
    summary = (f"w_di force 0 at k_bar_T = 0 (analytic within {100 * err_a:.0f} %); w_co force "
               f"0 at m_d = m (within {100 * err_b:.0f} %); w_es force {es_f:.0e} N")
    return ExperimentResult("robustness", metrics=metrics, claims=claims, figures=figures,
                            summary=summary, notes=notes)
