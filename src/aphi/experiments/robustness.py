"""Experiment ``robustness``: the paper's Sec. 2.4 made quantitative, from the shipped sweeps.

Four sweeps (``aphi/sweep/studies/*.toml``, runnable alone with ``aphi sweep``), each figure
setting the simulated metric beside the analytic prediction of :mod:`aphi.control.robustness`.
They start from the user's configuration (the ``paper`` preset by default) with the study's
noise level; a study refuses a user's explicit setting of what it sets or sweeps.

(a) state noise against ``k_bar_T``: the damping-injection disturbance force (48) has rms
    ``k_T (m_d/m)^2 sigma_v`` at hover (``b~ . n_v`` has the velocity-noise std) and vanishes
    at ``k_bar_T = 0``;
(b) wrench-measurement noise against ``m_d``: the wrench-compensation force (53) has rms
    ``|1 - m_d/m| sigma_f`` and vanishes at ``m_d = m``;
(c) attitude noise through the energy shaping (43): no force at all, a torque bounded by
    ``K_p eta_N``;
(d) torque-measurement noise against ``N``: the printed torque part of (53)-(55),
    ``(I - N) tau_N``, against the closed-loop effect ``(I - N T M_qr^-1) tau_N`` (the noisy
    torque also enters the pre-compensation (8)), both set beside the target-dynamics residual
    measured on the physical plant.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.explicit import is_explicit, set_path
from aphi.config.loader import ConfigError, parse_override
from aphi.config.models import AphiConfig
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.experiments.settings import ExperimentSettings, Requirement
from aphi.sweep import load_spec, run_sweep
from aphi.sweep.plots import metric_vs_param
from aphi.sweep.spec import SweepSpec, base_config

__all__ = ["SETTINGS", "STUDIES", "preflight", "run_robustness", "study_spec_path"]

STUDIES = ("kT_state_noise", "md_wrench_noise", "es_attitude_noise", "tau_wrench_noise")

SETTINGS = ExperimentSettings(
    "robustness",
    requires=(
        Requirement("physics", "builtin", "runs on the built-in physics only"),
        Requirement("sensing.state_source", "true",
                    "analyses the measurement noise (34)/(51) of the true state, which the "
                    "UKF estimate replaces: run it with state_source = 'true' (the rotor "
                    "model is fine)"),
    ),
)


def study_spec_path(name: str) -> Path:
    return Path(str(resources.files("aphi.sweep") / "studies" / f"{name}.toml"))


def _studies(cfg: AphiConfig) -> dict[str, SweepSpec]:
    """The shipped studies, each starting from ``cfg`` (the user's model): refuses a user's
    explicit setting of an entry that a study sets or sweeps."""
    specs = {name: load_spec(study_spec_path(name)) for name in STUDIES}
    problems = []
    for name, spec in specs.items():
        owned = [".".join(parse_override(o)[0]) for o in spec.overrides]
        owned += [p.key for p in spec.param]
        problems += [f"{path}: the study {name} sets it (its noise level or swept entry); "
                     "it cannot also take your value" for path in owned
                     if is_explicit(cfg, path)]
    if problems:
        raise ConfigError("robustness: " + "\n  ".join(problems))
    return specs


def _base_json(cfg: AphiConfig) -> str:
    return json.dumps(cfg.model_dump(mode="json"))


def preflight(cfg: AphiConfig) -> None:
    """The studies' specs and base configurations (the user's model with their overrides)."""
    for spec in _studies(cfg).values():
        base_config(spec, _base_json(cfg))


def _mean_by(rows: list[dict[str, Any]], key: str, metric: str) -> dict[float, float]:
    out: dict[float, list[float]] = {}
    for r in rows:
        if r["status"] == "ok":
            out.setdefault(float(r[key]), []).append(float(r[metric]))
    return {k: float(np.mean(v)) for k, v in sorted(out.items())}


@register("robustness", "Robustness to measurement noise", "Sec. 2.4, eqs. (43)-(55)",
          settings=SETTINGS, preflight=preflight)
def run_robustness(cfg: AphiConfig, out_dir: Path, progress: Progress) -> ExperimentResult:
    rows: dict[str, list[dict[str, Any]]] = {}
    notes: list[str] = []
    specs = _studies(cfg)
    base = _base_json(cfg)
    for j, (name, spec) in enumerate(specs.items()):
        progress(name, j / len(STUDIES))
        res = run_sweep(spec, out_dir / name, base_json=base)
        rows[name] = res.rows
    # the noise levels behind the predictions, as the studies set them
    sigma_v = float(base_config(specs["kT_state_noise"], base).sensing.noise.velocity_mps[2])
    sigma_f = float(base_config(specs["md_wrench_noise"], base).sensing.noise.wrench[2])
    figures = _figures(cfg, rows, sigma_v, sigma_f, out_dir)
    progress("done", 1.0)
    metrics: dict[str, Any] = {
        name: {"samples": len(r), "ok": sum(x["status"] == "ok" for x in r)}
        for name, r in rows.items()}
    claims = [_claim_a(rows["kT_state_noise"], sigma_v, metrics),
              _claim_b(rows["md_wrench_noise"], sigma_f, cfg.vehicle.m, metrics),
              _claim_c(rows["es_attitude_noise"], metrics),
              *_claims_d(rows["tau_wrench_noise"],
                         base_config(specs["tau_wrench_noise"], base), metrics)]
    for name, r in rows.items():
        bad = [x for x in r if x["status"] != "ok"]
        if bad:
            notes.append(f"{name}: {len(bad)} of {len(r)} samples did not run "
                         f"({bad[0]['status']}: {bad[0]['error']})")
    summary = "; ".join(f"{c.statement.split(':')[0]}: {c.status}" for c in claims)
    return ExperimentResult("robustness", metrics=metrics, claims=claims, figures=figures,
                            summary=summary, notes=notes)


def _figures(cfg: AphiConfig, rows: dict[str, list[dict[str, Any]]], sigma_v: float,
             sigma_f: float, out_dir: Path) -> list[str]:
    m = cfg.vehicle.m
    out: list[str] = []

    def fig(study: str, key: str, metric: str, name: str, **kw: Any) -> None:
        if any(r["status"] == "ok" for r in rows[study]):
            metric_vs_param(rows[study], key, metric, out_dir / name, **kw)
            out.append(name)

    fig("kT_state_noise", "idapbc.k_bar_T", "rms_di_force_N", "a_di_force.png",
        prediction=lambda k: k * sigma_v,
        prediction_label="analytic: k_bar_T sigma_v",
        title="(a) damping injection under state noise")
    fig("kT_state_noise", "idapbc.k_bar_T", "rms_vertical_position_error_m",
        "a_position_error.png", title="(a) vertical position error under state noise")
    fig("md_wrench_noise", "idapbc.m_d", "rms_co_force_N", "b_co_force.png",
        prediction=lambda md: np.abs(1.0 - md / m) * sigma_f,
        prediction_label="analytic: |1 - m_d/m| sigma_f",
        title="(b) wrench compensation under wrench-measurement noise")
    fig("md_wrench_noise", "idapbc.m_d", "rms_vertical_position_error_m",
        "b_position_error.png",
        title="(b) vertical position error under wrench-measurement noise")
    c = rows["es_attitude_noise"]
    bound = _mean_by(c, "sensing.noise.attitude_rad", "max_Kp_eta_noise_Nm")
    if bound:
        bx, by = np.array(list(bound)), np.array(list(bound.values()))
        fig("es_attitude_noise", "sensing.noise.attitude_rad", "max_es_torque_Nm",
            "c_es_torque.png", prediction=lambda s: np.interp(s, bx, by),
            prediction_label="bound: max |K_p eta_N| of the same noise",
            title="(c) energy shaping under attitude noise: torque only")
    d = _by_n(rows["tau_wrench_noise"])
    if d:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = np.array(list(d))
        sim = np.array([v["rms_torque_residual_Nm"] for v in d.values()])
        printed = np.array([v["rms_torque_noise_printed_Nm"] for v in d.values()])
        closed = np.array([v["rms_torque_noise_closed_loop_Nm"] for v in d.values()])
        f, ax = plt.subplots(figsize=(6.5, 4))
        ax.plot(n, sim, "o", color="tab:blue", ms=7, label="simulated: target residual on the "
                "physical plant")
        ax.plot(n, closed, "k--", label="closed loop: (I - N T M_qr^-1) tau_N")
        ax.plot(n, printed, ":", color="tab:red", label="printed (55): (I - N) tau_N")
        ax.axvline(float(np.asarray(cfg.vehicle.M_qr)[1, 1]), color="0.6", lw=0.8)
        ax.set_xlabel("N_xx = N_yy (kg m^2); grey: M_qr,yy")
        ax.set_ylabel("rms torque disturbance (N m)")
        ax.set_title("(d) torque-measurement noise through IDA-PBC and (8)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        f.tight_layout()
        f.savefig(out_dir / "d_torque_noise.png", dpi=110)
        plt.close(f)
        out.append("d_torque_noise.png")
    return out


def _not_tested(statement: str, paper: str, why: str) -> Claim:
    return Claim(statement, paper, f"not tested: {why}", None)


def _claim_a(a: list[dict[str, Any]], sigma_v: float, metrics: dict[str, Any]) -> Claim:
    st, paper = "The damping-injection disturbance force vanishes as k_T -> 0", \
        "Sec. 2.4.2, eq. (48)"
    di = _mean_by(a, "idapbc.k_bar_T", "rms_di_force_N")
    pe = _mean_by(a, "idapbc.k_bar_T", "rms_vertical_position_error_m")
    metrics["a_rms_di_force_N_by_k_bar_T"] = di
    metrics["a_rms_vertical_position_error_m_by_k_bar_T"] = pe
    ks = np.array(list(di))
    if ks.size < 2 or ks[0] != 0.0 or sigma_v <= 0.0:
        return _not_tested(st, paper, "the study needs k_bar_T = 0 and a positive value "
                           "that ran, and velocity noise")
    dv = np.array(list(di.values()))
    pred = ks * sigma_v
    err = float(np.max(np.abs(dv[ks > 0] - pred[ks > 0]) / pred[ks > 0]))
    return Claim(st, paper,
                 f"rms force {dv[0]:.4f} N at k_bar_T = 0, {dv[-1]:.3f} N at {ks[-1]:g}; within "
                 f"{100 * err:.1f} % of k_bar_T sigma_v; vertical position error "
                 f"{1000 * pe[ks[0]]:.2f} mm at 0 vs {1000 * pe[ks[-1]]:.2f} mm at {ks[-1]:g}",
                 bool(dv[0] == 0.0 and np.all(np.diff(dv) > 0) and err < 0.15
                      and pe[ks[0]] <= pe[ks[-1]]))


def _claim_b(b: list[dict[str, Any]], sigma_f: float, m: float, metrics: dict[str, Any]
             ) -> Claim:
    st, paper = "The wrench-compensation disturbance force vanishes at m_d = m", \
        "Sec. 2.4.3, eqs. (53)-(55)"
    co = _mean_by(b, "idapbc.m_d", "rms_co_force_N")
    metrics["b_rms_co_force_N_by_m_d"] = co
    mds = np.array(list(co))
    if m not in co or mds.size < 2 or sigma_f <= 0.0:
        return _not_tested(st, paper, f"the study's m_d values that ran ({mds.tolist()}) must "
                           f"include m = {m:g} kg and another value, with force noise")
    cv = np.array(list(co.values()))
    pred = np.abs(1 - mds / m) * sigma_f
    nz = pred > 0
    err = float(np.max(np.abs(cv[nz] - pred[nz]) / pred[nz]))
    return Claim(st, paper,
                 f"rms force {co[m]:.4f} N at m_d = m, {cv[0]:.3f} N at m_d = {mds[0]:g} and "
                 f"{cv[-1]:.3f} N at {mds[-1]:g}; within {100 * err:.1f} % of "
                 "|1 - m_d/m| sigma_f", bool(co[m] == 0.0 and err < 0.15))


def _claim_c(c: list[dict[str, Any]], metrics: dict[str, Any]) -> Claim:
    st, paper = "Energy shaping under attitude noise produces a bounded torque only", \
        "Sec. 2.4.1, eq. (43)"
    ok = [r for r in c if r["status"] == "ok"]
    metrics["c_max_es_torque_Nm_by_noise"] = _mean_by(c, "sensing.noise.attitude_rad",
                                                      "max_es_torque_Nm")
    if not ok:
        return _not_tested(st, paper, "no sample of the study ran")
    es_f = max(float(r["max_es_force_N"]) for r in ok)
    es_ok = all(r["max_es_torque_Nm"] <= r["max_Kp_eta_noise_Nm"] * (1 + 1e-12) for r in ok)
    return Claim(st, paper, f"largest force part {es_f:.1e} N; torque <= max |K_p eta_N| in "
                 f"every sample: {es_ok}", bool(es_f == 0.0 and es_ok))


def _by_n(rows: list[dict[str, Any]]) -> dict[float, dict[str, float]]:
    """Study (d): the means of its metrics per N_yy."""
    out: dict[float, list[dict[str, Any]]] = {}
    for r in rows:
        if r["status"] == "ok":
            n = r["idapbc.N"]
            arr = np.asarray(json.loads(n) if isinstance(n, str) else n, dtype=float)
            out.setdefault(float(arr[1] if arr.ndim == 1 else arr[1, 1]), []).append(r)
    keys = ("rms_torque_residual_Nm", "rms_torque_noise_printed_Nm",
            "rms_torque_noise_closed_loop_Nm")
    return {n: {k: float(np.mean([r[k] for r in rs])) for k in keys}
            for n, rs in sorted(out.items())}


def _loop_stability(cfg: AphiConfig, rows: list[dict[str, Any]],
                    d: dict[float, dict[str, Any]]) -> None:
    """Study (d): whether the whole loop is internally stable about hover at each N (the
    eigenvalues of its linearization, :mod:`aphi.sim.linearize`), into ``d``."""
    from aphi.sim.linearize import closed_loop_eigenvalues
    from aphi.sim.simulator import SimulationError

    full: dict[float, np.ndarray] = {}
    for r in rows:
        n = r["idapbc.N"]
        arr = np.asarray(json.loads(n) if isinstance(n, str) else n, dtype=float)
        mat = np.diag(arr) if arr.ndim == 1 else arr
        full.setdefault(float(mat[1, 1]), mat)
    for nyy, v in d.items():
        c = cfg.model_copy(deep=True)
        set_path(c, "idapbc.N", full[nyy])
        try:
            r = closed_loop_eigenvalues(c)
        except (SimulationError, ValueError) as exc:     # the hover itself was not reached
            v["loop_stable_about_hover"] = False
            v["least_stable_rate_per_s"] = None
            v["linearization_note"] = str(exc)
            continue
        v["loop_stable_about_hover"] = bool(r["stable"])
        v["least_stable_rate_per_s"] = float(complex(r["rate"][0]).real)


def _claims_d(rows: list[dict[str, Any]], cfg: AphiConfig, metrics: dict[str, Any]
              ) -> list[Claim]:
    """Study (d)'s claims; ``cfg``: the configuration its sweep started from."""
    st1 = "Printed (55), torque part: noise tau_N disturbs the closed loop by (I - N) tau_N"
    st2 = ("Closed loop (this project): the torque noise disturbs N eta_dd by "
           "(I - N T M_qr^-1) tau_N, zero at N = M_qr")
    paper = "Sec. 2.4.3, eqs. (53)-(55), torque part"
    d = _by_n(rows)
    _loop_stability(cfg, rows, d)
    metrics["d_torque_noise_by_N_yy"] = d
    if len(d) < 2:
        why = "fewer than two values of N ran"
        return [_not_tested(st1, paper, why), _not_tested(st2, paper, why)]
    n = np.array(list(d))
    sim = np.array([v["rms_torque_residual_Nm"] for v in d.values()])
    printed = np.array([v["rms_torque_noise_printed_Nm"] for v in d.values()])
    closed = np.array([v["rms_torque_noise_closed_loop_Nm"] for v in d.values()])
    scale = float(np.max(sim))
    err_p = float(np.max(np.abs(printed - sim))) / scale
    err_c = float(np.max(np.abs(closed - sim))) / scale
    txt = (f"simulated rms {', '.join(f'{v:.4f}' for v in sim)} N m at N_yy = "
           f"{', '.join(f'{x:g}' for x in n)}; printed prediction "
           f"{', '.join(f'{v:.4f}' for v in printed)}; closed loop "
           f"{', '.join(f'{v:.4f}' for v in closed)}")
    ratio = ", ".join(f"{p / s:.2f}" if s > 1e-2 * scale else f"{p:.4f} N m vs ~0"
                      for p, s in zip(printed, sim, strict=True))
    unstable = [f"{x:g} (" + (f"{v['least_stable_rate_per_s']:+.3g} 1/s" if
                             v["least_stable_rate_per_s"] is not None else "no hover") + ")"
                for x, v in d.items() if not v["loop_stable_about_hover"]]
    if unstable:
        txt += ("; the linearized loop about hover (aphi config check) is unstable at N_yy = "
                + ", ".join(unstable) + ": a slowly growing mode there, not a steady residual")
    return [
        Claim(st1, paper, f"{txt}; printed / simulated: {ratio}; largest difference "
              f"{100 * err_p:.0f} % of the largest value", bool(err_p < 0.05)),
        Claim(st2, paper, f"{txt}; largest difference {100 * err_c:.1e} % of the largest "
              "value", bool(err_c < 1e-6)),
    ]
