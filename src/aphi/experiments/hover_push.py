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

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig
from aphi.control.actuator_compensation import SAT_COMP
from aphi.experiments.metrics import (
    energy_balance,
    energy_residual,
    identify_axis,
    percent_text,
    settling_time,
    stack_metrics,
)
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.experiments.settings import ExperimentSettings, Requirement, inertia_cases
from aphi.report.animation3d import render_or_note
from aphi.sim.log import SimLog
from aphi.sim.simulator import (
    Scenario,
    check_run_size,
    simulate,
    simulate_batches,
)

__all__ = [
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
    "run_hover_push",
    "where_methods_hold",
]

PITCH, ROLL = 1, 0

SETTINGS = ExperimentSettings(
    "hover-push", "hover_push",
    per_case=(("idapbc.N", "experiments.hover_push.N_small and N_big"),),
    requires=(Requirement("physics", "builtin", "runs on the built-in physics only (MuJoCo "
                                               "is the contact experiments' cross-check)"),),
)


def case_configs(cfg: AphiConfig) -> dict[str, AphiConfig]:
    """The two cases of Fig. 7: everything equal but ``N``."""
    base = SETTINGS.resolve(cfg)
    hp = base.experiments.hover_push
    return inertia_cases(base, hp.N_small, hp.N_big)


def scenario(cfg: AphiConfig) -> Scenario:
    hp = cfg.experiments.hover_push
    return Scenario.hover(cfg, hp.duration_s, hp.hover_position_world_m, hp.push)


def push_window(cfg: AphiConfig) -> tuple[float, float] | None:
    """First start and last end (s) of the pushes that start inside the run; None if no push
    starts before the end of the run (then nothing is excited and nothing can be measured)."""
    hp = cfg.experiments.hover_push
    push = [p for p in hp.push if p.start_s < hp.duration_s]
    if not push:
        return None
    return min(p.start_s for p in push), max(p.start_s + p.duration_s for p in push)


MIN_PUSH_SAMPLES = 10
"""Claims are judged only when the push lasts at least this many control periods."""
MIN_PITCH_EXCITATION_RAD = 5e-3
"""... and moves the pitch of both cases by at least this much (the identified axis)."""

NO_PUSH = ("no push starts inside the run (experiments.hover_push.push is empty or starts "
           "after duration_s): there is no response to measure")


def preflight(cfg: AphiConfig) -> None:
    """Build both cases and their scenarios (and the scans') and check the log sizes."""
    cases = list(case_configs(cfg).values())
    check_run_size(cases, [scenario(c) for c in cases])
    hp = cfg.experiments.hover_push
    n_scan = len(hp.damping_scan)
    if cfg.vehicle.rotors.enabled:
        n = len(hp.compensation_scan)
        n_scan = max(n_scan, n * len(hp.motor_lag_scan_s),
                     n * len(hp.tau_mismatch_scan) + 2 * n + 2, n + 1, len(hp.inertia_scan))
        from aphi.sim.simulator import hover_rotor_speed

        rot = cfg.vehicle.rotors
        w = hover_rotor_speed(cfg) * math.sqrt(hp.heavy_vehicle_factor)
        if w > rot.omega_max_radps:
            raise ValueError(
                f"experiments.hover_push.heavy_vehicle_factor = {hp.heavy_vehicle_factor:g}: "
                f"that vehicle hovers at {w:.0f} rad/s, above vehicle.rotors.omega_max_radps "
                f"({rot.omega_max_radps:g}); lower the factor")
    check_run_size(cases * max(1, n_scan), [scenario(c) for c in cases] * max(1, n_scan))


def case_metrics(cfg: AphiConfig, log: SimLog) -> dict[str, Any]:
    """Metrics of one case; those that need the push's response are None when no push
    starts inside the run, with the reason in ``not_measured``."""
    hp = cfg.experiments.hover_push
    t = log.t
    window = push_window(cfg)
    n_cmd = float(cfg.idapbc.N[PITCH, PITCH])
    n_roll = float(cfg.idapbc.N[ROLL, ROLL])
    pos_err = np.linalg.norm(log["p"] - log["p_d"], axis=1)
    energy = energy_balance(log)
    out: dict[str, Any] = {
        "N": np.asarray(cfg.idapbc.N).tolist(),
        "max_position_error_m": float(pos_err.max()),
        "damping_ratio_pitch": float(cfg.idapbc.K_bar_R[PITCH, PITCH]
                                     / (2.0 * math.sqrt(cfg.idapbc.K_p[PITCH, PITCH] * n_cmd))),
        "energy": energy,
        "energy_balance_residual": energy["residual_relative"],
        **stack_metrics(cfg, log),
    }
    response = ("settling_time_s", "attitude_error_settling_time_s", "peak_pitch_rad",
                "identified_N", "identified_N_relative_error", "identified_N_roll",
                "identified_N_roll_relative_error", "identified")
    if window is None:
        out.update(dict.fromkeys(response))
        out["not_measured"] = dict.fromkeys(response, NO_PUSH)
        if out["energy_balance_residual"] is None:
            out["not_measured"]["energy_balance_residual"] = energy["residual_note"]
        return out
    t0 = window[0]
    theta = log["eta"][:, PITCH]
    err = theta - log["eta_star"][:, PITCH]
    before = max(0.0, t0 - 0.2)
    ident = {axis: identify_axis(log, k, before, float(t[-1])).as_dict()
             for axis, k in (("roll", ROLL), ("pitch", PITCH))}
    out.update({
        "settling_time_s": settling_time(t, theta, t0, hp.settle_band),
        "attitude_error_settling_time_s": settling_time(t, err, t0, hp.settle_band),
        "peak_pitch_rad": float(np.max(np.abs(theta[t >= t0] - theta[t <= t0].mean()))),
        "identified_N": ident["pitch"]["N"],
        "identified_N_relative_error": abs(ident["pitch"]["N"] - n_cmd) / n_cmd,
        "identified_N_roll": ident["roll"]["N"],
        "identified_N_roll_relative_error": abs(ident["roll"]["N"] - n_roll) / n_roll,
        "identified": ident,
    })
    if out["energy_balance_residual"] is None:
        out["not_measured"] = {"energy_balance_residual": energy["residual_note"]}
    return out


def _scan(cfg: AphiConfig, points: list[dict[str, Any]],
          modify: Callable[[AphiConfig, dict[str, Any]], None],
          cases: tuple[str, ...] = ("small", "big"), predict: bool = False
          ) -> list[dict[str, Any]]:
    """The ``cases`` at each point of a scan (a dict of what is varied, applied by
    ``modify``): settling times, damping ratio, identified N, the energy residual, and (both
    cases) whether the settling claim holds. A variant that diverges is recorded with its
    status, not fatal. With ``predict`` each variant's loop is linearized about hover before
    it flies (:func:`~aphi.sim.linearize.closed_loop_eigenvalues`, on the true state):
    ``{case}_predicted_stable`` and the least stable mode's rate ``{case}_least_stable_rate_per_s``
    (1/s; positive grows)."""
    from aphi.sim.linearize import closed_loop_eigenvalues

    all_cases = case_configs(cfg)
    cfgs, names = [], []
    for j, point in enumerate(points):
        for name in cases:
            cc = all_cases[name].model_copy(deep=True)
            modify(cc, point)
            cfgs.append(cc)
            names.append((j, name))
    predicted: list[tuple[bool | None, float | None]] = []
    for c in cfgs if predict else []:
        try:
            r = closed_loop_eigenvalues(c)
            predicted.append((bool(r["stable"]), float(complex(r["rate"][0]).real)))
        except ValueError:          # the hover to linearize about diverged: unstable
            predicted.append((False, None))
    logs = simulate_batches(cfgs, [scenario(c) for c in cfgs])
    window = push_window(cfg)
    assert window is not None, "scans need a push inside the run"
    t0 = window[0]
    band = cfg.experiments.hover_push.settle_band
    rows: dict[int, dict[str, Any]] = {}
    for k, ((j, name), c, log) in enumerate(zip(names, cfgs, logs, strict=True)):
        row = rows.setdefault(j, {**points[j],
                                  "K_bar_R_pitch": float(c.idapbc.K_bar_R[PITCH, PITCH]),
                                  "k_d": float(c.idapbc.k_d)})
        th = log["eta"][:, PITCH]
        ok = log.status == "ok"
        n = float(c.idapbc.N[PITCH, PITCH])
        row[f"{name}_status"] = log.status
        if predict:
            row[f"{name}_predicted_stable"], row[f"{name}_least_stable_rate_per_s"] = \
                predicted[k]
        row[f"{name}_settling_time_s"] = settling_time(log.t, th, t0, band) if ok else None
        row[f"{name}_attitude_error_settling_time_s"] = settling_time(
            log.t, th - log["eta_star"][:, PITCH], t0, band) if ok else None
        row[f"{name}_damping_ratio"] = float(c.idapbc.K_bar_R[PITCH, PITCH]
                                             / (2 * math.sqrt(c.idapbc.K_p[PITCH, PITCH] * n)))
        row[f"{name}_identified_N_relative_error"] = abs(
            identify_axis(log, PITCH, max(0.0, t0 - 0.2), float(log.t[-1])).N - n) / n \
            if ok else None
        # roll: the push on the tool tip excites both axes (the tip is off both at 45 deg)
        n_r = float(c.idapbc.N[ROLL, ROLL])
        row[f"{name}_identified_N_roll_relative_error"] = abs(
            identify_axis(log, ROLL, max(0.0, t0 - 0.2), float(log.t[-1])).N - n_r) / n_r \
            if ok else None
        row[f"{name}_energy_balance_residual"] = (
            energy_balance(log)["residual_relative"] if ok else None)
        if c.vehicle.rotors.enabled:
            row[f"{name}_compensation_cut_fraction"] = (
                float(np.mean((log["saturation"].astype(int) & SAT_COMP) > 0)) if ok else None)
    out = []
    for row in rows.values():
        if "small_status" not in row or "big_status" not in row:
            out.append(row)
            continue
        s, b = row["small_settling_time_s"], row["big_settling_time_s"]
        both_ok = row["small_status"] == "ok" and row["big_status"] == "ok"
        # None (not tested): neither case settled, so the two cannot be compared
        row["claim_holds"] = (None if both_ok and s is None and b is None else
                              bool(both_ok and s is not None and (b is None or b > s)))
        out.append(row)
    return out


def damping_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """Both cases with ``K_bar_R`` (roll, pitch) scaled by each factor of the scan."""

    def scale(c: AphiConfig, point: dict[str, Any]) -> None:
        kb = np.array(c.idapbc.K_bar_R, dtype=float)
        kb[:2, :2] *= point["K_bar_R_factor"]
        # keep Remark 1 (K_bar_R - k_d N > 0) at the lowest damping; k_d does not enter
        # the closed loop (28), so the scan still varies K_bar_R alone
        c.idapbc.k_d = min(c.idapbc.k_d, 0.5 * float(np.min(np.diag(kb)[:2]
                                                            / np.diag(c.idapbc.N)[:2])))
        c.idapbc.K_bar_R = kb

    return _scan(cfg, [{"K_bar_R_factor": f} for f in cfg.experiments.hover_push.damping_scan],
                 scale)


def _compensations(cfg: AphiConfig) -> list[str]:
    return list(cfg.experiments.hover_push.compensation_scan)


def motor_lag_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """With the rotor model on: both cases for each motor time constant of the scan and each
    actuator compensation (the controller's model follows the plant's lag)."""

    return _scan(cfg, [{"tau_motor_s": tau, "method": m}
                       for m in _compensations(cfg)
                       for tau in cfg.experiments.hover_push.motor_lag_scan_s], _set_motor_lag)


def _set_motor_lag(c: AphiConfig, point: dict[str, Any]) -> None:
    """A lag-scan point on ``c``: symmetric motors of ``tau_motor_s`` (the controller's model
    follows them) and the compensation ``method``."""
    set_path(c, "vehicle.rotors.tau_motor_s", point["tau_motor_s"])
    set_path(c, "vehicle.rotors.tau_motor_down_s", None)
    set_path(c, "actuator_compensation.method", point["method"])


def mismatch_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """With the rotor model on: the controller's motor model wrong by a factor
    (``tau_hat / tau``, both directions), and a plant that spins down
    ``asymmetric_down_factor`` times slower than up under a controller with a symmetric
    model (``tau_hat = tau``), for each compensation and for rotor-speed feedback on measured
    speeds (the ESC telemetry)."""
    hp = cfg.experiments.hover_push
    tau = cfg.vehicle.rotors.tau_motor_s

    def mismatch(c: AphiConfig, point: dict[str, Any]) -> None:
        set_path(c, "actuator_compensation.method", point["method"])
        if point["rotor_speed_source"] == "telemetry":
            set_path(c, "vehicle.rotors.telemetry.enabled", True)
            set_path(c, "actuator_compensation.rotor_speed_source", "telemetry")
        up, down = point["plant_tau_up_s"], point["plant_tau_down_s"]
        set_path(c, "vehicle.rotors.tau_motor_s", up)
        set_path(c, "vehicle.rotors.tau_motor_down_s", None if down == up else down)
        set_path(c, "actuator_compensation.tau_up_s", point["tau_hat_ratio"] * up)
        set_path(c, "actuator_compensation.tau_down_s",
                 down if point.get("matched_down") else point["tau_hat_ratio"] * up)

    variants = [(m, "model") for m in _compensations(cfg) if m != "none"]
    if "rotor_speed_feedback" in _compensations(cfg):
        # the same feedback on measured rotor speeds (ESC telemetry) absorbs the model error
        variants.append(("rotor_speed_feedback", "telemetry"))
    points: list[dict[str, Any]] = [
        {"method": m, "rotor_speed_source": src, "tau_hat_ratio": r, "plant_tau_up_s": tau,
         "plant_tau_down_s": tau}
        for m, src in [("none", "model"), *variants]
        for r in (hp.tau_mismatch_scan if m != "none" else [1.0])]
    up = tau if hp.asymmetric_up_s is None else hp.asymmetric_up_s
    down = hp.asymmetric_down_factor * up
    points += [{"method": m, "rotor_speed_source": src, "tau_hat_ratio": 1.0,
                "plant_tau_up_s": up, "plant_tau_down_s": down}
               for m, src in [("none", "model"), *variants]]
    # the same asymmetric plant under a controller whose model is asymmetric too (matched)
    points += [{"method": m, "rotor_speed_source": "model", "tau_hat_ratio": 1.0,
                "plant_tau_up_s": up, "plant_tau_down_s": down, "matched_down": True}
               for m, _ in variants if _ == "model"]
    return _scan(cfg, points, mismatch)


def _n_errors(row: dict[str, Any], case: str) -> list[float] | None:
    """A scan row's identified-N errors of ``case`` (pitch, roll); None if it did not run."""
    got = [row.get(f"{case}_identified_N{ax}_relative_error") for ax in ("", "_roll")]
    return [float(e) for e in got if e is not None] if None not in got else None


def _holds_n(row: dict[str, Any], case: str, tol: float) -> bool:
    """``case`` of a scan row ran and identified N within ``tol`` on pitch and roll."""
    errs = _n_errors(row, case)
    return row.get(f"{case}_status") == "ok" and errs is not None and max(errs) < tol


def authority_scan(cfg: AphiConfig, lag_scan: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """With the rotor model on: the compensated points of the lag scan where a case misses
    ``N_tolerance`` while its compensated command was cut by the rotors' range, flown again
    with ``authority_rotor_range_radps`` (each row: the point, the rotors' range, the result)."""
    hp = cfg.experiments.hover_push
    lo, hi = hp.authority_rotor_range_radps
    rot = cfg.vehicle.rotors
    points = [{"tau_motor_s": r["tau_motor_s"], "method": r["method"],
               "omega_min_radps": lo, "omega_max_radps": hi,
               "vehicle_rotor_range_radps": [rot.omega_min_radps, rot.omega_max_radps]}
              for r in lag_scan if r["method"] != "none" and any(
                  not _holds_n(r, c, hp.N_tolerance)
                  and (r.get(f"{c}_compensation_cut_fraction") or 0.0) > 0.0
                  for c in ("small", "big"))]
    if not points:
        return []

    def widen(c: AphiConfig, point: dict[str, Any]) -> None:
        _set_motor_lag(c, point)
        set_path(c, "vehicle.rotors.omega_min_radps", point["omega_min_radps"])
        set_path(c, "vehicle.rotors.omega_max_radps", point["omega_max_radps"])

    return _scan(cfg, points, widen)


def inertia_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """With the rotor model on: the small case with ``N`` of roll and pitch set to each value
    of ``inertia_scan`` (the configured compensation and motors), each point's loop
    eigenvalues about hover computed before it flies (``small_predicted_stable``)."""

    def inertia(c: AphiConfig, point: dict[str, Any]) -> None:
        N = np.array(c.idapbc.N, dtype=float)
        N[ROLL, ROLL] = N[PITCH, PITCH] = point["N_roll_pitch"]
        set_path(c, "idapbc.N", N)

    return _scan(cfg, [{"N_roll_pitch": n} for n in cfg.experiments.hover_push.inertia_scan],
                 inertia, cases=("small",), predict=True)


def heavy_vehicle(cfg: AphiConfig) -> dict[str, Any]:
    """With the rotor model on: both cases on a vehicle ``heavy_vehicle_factor`` times heavier
    (mass, inertia and ``m_d`` scaled; rotors, gains and ``N`` kept), predicted and flown."""
    f = cfg.experiments.hover_push.heavy_vehicle_factor

    def heavier(c: AphiConfig, point: dict[str, Any]) -> None:
        set_path(c, "vehicle.m", f * c.vehicle.m)
        set_path(c, "vehicle.M_qr", f * np.asarray(c.vehicle.M_qr))
        set_path(c, "idapbc.m_d", f * c.idapbc.m_d)

    return _scan(cfg, [{"mass_factor": f}], heavier, predict=True)[0]


def compensation_comparison(cfg: AphiConfig) -> dict[str, dict[str, Any]]:
    """With the rotor model on: both cases with each compensation, and the ideal stack (no
    rotor model, the true state) as the reference, with their full case metrics."""
    out: dict[str, dict[str, Any]] = {}
    cfgs, keys = [], []
    variants: list[tuple[str, AphiConfig]] = []
    for m in _compensations(cfg):
        c = cfg.model_copy(deep=True)
        set_path(c, "actuator_compensation.method", m)
        variants.append((m, c))
    ideal = cfg.model_copy(deep=True)
    set_path(ideal, "actuator_compensation.method", "none")
    set_path(ideal, "vehicle.rotors.enabled", False)
    set_path(ideal, "sensing.state_source", "true")
    variants.append(("ideal stack", ideal))
    for label, v in variants:
        for name, c in case_configs(v).items():
            cfgs.append(c)
            keys.append((label, name))
    logs = simulate_batches(cfgs, [scenario(c) for c in cfgs])
    for (label, name), c, log in zip(keys, cfgs, logs, strict=True):
        entry = out.setdefault(label, {})
        if log.status != "ok":
            entry[name] = {"status": log.status}
            continue
        cm = case_metrics(c, log)
        cm["status"] = "ok"
        if c.vehicle.rotors.enabled:
            cm["compensation_cut_fraction"] = float(
                np.mean((log["saturation"].astype(int) & SAT_COMP) > 0))
        entry[name] = cm
    return out


def where_methods_hold(lag_scan: list[dict[str, Any]], ideal_big_settle: float | None,
                       n_tolerance: float = 0.03, settle_tolerance: float = 0.15
                       ) -> dict[str, Any]:
    """Per compensation: the largest motor time constant of the scan up to which, at every
    scanned value, both cases' identified N (pitch and roll) are within ``n_tolerance`` and the
    big case settles within ``settle_tolerance`` of the ideal stack (None: not even the
    smallest)."""
    out: dict[str, Any] = {}
    for m in dict.fromkeys(r["method"] for r in lag_scan):
        rows = sorted((r for r in lag_scan if r["method"] == m), key=lambda r: r["tau_motor_s"])
        best = None
        for r in rows:
            b = r["big_settling_time_s"]
            ok = (all(_holds_n(r, c, n_tolerance) for c in ("small", "big")) and b is not None
                  and ideal_big_settle is not None
                  and abs(b - ideal_big_settle) <= settle_tolerance * ideal_big_settle)
            if not ok:
                break
            best = r["tau_motor_s"]
        out[m] = best
    return out


def _figures(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"small": "#d4a017", "big": "#7b2d8b"}
    window = push_window(cfg)
    t0, t1 = window if window is not None else (0.0, 0.0)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1]})
    for name, log in logs.items():
        n = float(getattr(cfg.experiments.hover_push, f"N_{name}")[PITCH, PITCH])
        axes[0].plot(log.t, log["eta"][:, PITCH], color=colors[name], lw=1.6,
                     label=rf"$\theta^{{{name[0]}}}$  ($N_{{yy}}$ = {n:g} kg m$^2$)")
        axes[0].plot(log.t, log["eta_star"][:, PITCH], color=colors[name], lw=0.9, ls="--",
                     label=rf"$\theta^{{*}}$ ({name}, from the tracker)")
    for name, ls in (("small", "-"), ("big", "--")):
        axes[1].plot(logs[name].t, logs[name]["w_ext"][:, 3 + PITCH],
                     color="k" if name == "small" else "m", ls=ls, lw=1.2,
                     label=rf"$\tau_{{e,y}}^{{{name[0]}}}$")
    for ax in axes:
        if window is not None:
            ax.axvspan(t0, t1, color="0.9", zorder=0)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_ylabel("pitch (rad)")
    axes[1].set_ylabel("external torque y (N m)")
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("Hover and push: pitch response for a small and a big desired inertia N")
    end = min(float(logs["small"].t[-1]), t0 + 7.0)
    axes[1].set_xlim(max(0.0, t0 - 0.5), end)
    fig.tight_layout()
    fig.savefig(out_dir / "pitch_response.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for name, log in logs.items():
        axes[0].plot(log.t, np.linalg.norm(log["p"] - log["p_d"], axis=1), color=colors[name],
                     label=name)
        axes[1].plot(log.t, energy_residual(log) * 1e3, color=colors[name], label=name)
    axes[0].set_ylabel("|p - p_d| (m)")
    axes[1].set_ylabel("energy residual (mJ)")
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("Position error and energy balance of Proposition 2")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "position_energy.png", dpi=120)
    plt.close(fig)
    return ["pitch_response.png", "position_energy.png"]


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


def _lag_row(r: dict[str, Any]) -> str:
    if r["big_status"] != "ok":
        return f"{r['tau_motor_s']:g} -> diverged"
    return (f"{r['tau_motor_s']:g} -> {_fmt_s(r['big_settling_time_s'])} / "
            f"{100 * r['big_identified_N_relative_error']:.0f} %")


def _fmt_s(v: float | None) -> str:
    return "not settled" if v is None else f"{v:.2f} s"


def _fmt_e(s: dict[str, Any], b: dict[str, Any]) -> str:
    r = [m["energy_balance_residual"] for m in (s, b)]
    return "not measured" if None in r else f"{max(r):.1e}"


def _claims(cfg: AphiConfig, metrics: dict[str, Any]) -> list[Claim]:
    """The paper's claims of Fig. 7 against the two cases' metrics; "not tested" (None)
    where the run measured nothing that could test them."""
    s, b = metrics["small"], metrics["big"]
    pushed = push_window(cfg) is not None
    settle_paper = ("Sec. 4.4, Fig. 7: 'when the desired inertia is bigger, it takes longer for "
                    "the system to reach its steady state'")
    ident_paper = "Sec. 2.3, eq. (28): the closed loop is a mass-spring-damper with inertia N"
    energy_paper = "Proposition 2, eqs. (30)-(31)"
    settle_st = "Bigger desired inertia N settles more slowly after a push"
    ident_st = "IDA-PBC assigns the commanded apparent rotational inertia"
    energy_st = "The controlled system is (cyclo-)passive: energy stored + dissipated = supplied"
    if not pushed:
        return [Claim(settle_st, settle_paper, NO_PUSH, None),
                Claim(ident_st, ident_paper, NO_PUSH, None),
                Claim(energy_st, energy_paper, NO_PUSH, None)]
    window = push_window(cfg)
    assert window is not None
    n_push = (window[1] - window[0]) * cfg.rates.control_hz
    if n_push < MIN_PUSH_SAMPLES:
        why = (f"not tested: the push lasts {window[1] - window[0]:g} s, {n_push:.3g} control "
               f"periods at {cfg.rates.control_hz:g} Hz; a response needs at least "
               f"{MIN_PUSH_SAMPLES} samples of the push")
        return [Claim(settle_st, settle_paper, why, None),
                Claim(ident_st, ident_paper, why, None),
                Claim(energy_st, energy_paper, why, None)]
    peak = min(s["peak_pitch_rad"], b["peak_pitch_rad"])
    untested: str | None = None
    if peak < MIN_PITCH_EXCITATION_RAD:
        untested = (f"not tested: the push excites pitch by at most {peak:.2g} rad (below "
                    f"{MIN_PITCH_EXCITATION_RAD:g} rad; a push through the CoM or along the "
                    "thrust axis makes no pitch torque): there is no pitch response to settle "
                    "or to identify N from")
    elif cfg.idapbc.schedule.mode != "fixed":
        untested = ("not tested: idapbc.schedule switches N on contact during the run, so "
                    "neither the settling of a fixed N nor the commanded N can be judged")
    energy_claim = _energy_claim(cfg, s, b, energy_st, energy_paper)
    if untested is not None:
        return [Claim(settle_st, settle_paper, untested, None),
                Claim(ident_st, ident_paper, untested, None), energy_claim]
    ss, bs = s["settling_time_s"], b["settling_time_s"]
    settle: bool | None
    if ss is None and bs is None:
        settle = None
    else:
        settle = ss is not None and (bs is None or bs > ss)
    scan = metrics.get("damping_scan") or []
    n_hold = sum(r["claim_holds"] is True for r in scan)
    settle_txt = (f"pitch settling (2 %): small {_fmt_s(ss)}, big {_fmt_s(bs)}; attitude "
                  f"error: small {_fmt_s(s['attitude_error_settling_time_s'])}, big "
                  f"{_fmt_s(b['attitude_error_settling_time_s'])}. Holds in {n_hold}/"
                  f"{len(scan)} damping levels of the scan: only while both cases are "
                  "underdamped")
    if settle is None:
        settle_txt = "neither case settled within the run, so their settling cannot be " \
                     "compared; " + settle_txt
    ident_ok = all(metrics[k][f"identified_N{ax}_relative_error"] < 0.02
                   for k in ("small", "big") for ax in ("", "_roll"))
    return [
        Claim(settle_st, settle_paper, settle_txt, settle),
        Claim(ident_st, ident_paper,
              f"identified N_yy: small {s['identified_N']:.5f} (commanded "
              f"{s['N'][1][1]:g}), big {b['identified_N']:.5f} (commanded {b['N'][1][1]:g}); "
              f"errors {100 * s['identified_N_relative_error']:.2f} %, "
              f"{100 * b['identified_N_relative_error']:.2f} %; roll N_xx: errors "
              f"{100 * s['identified_N_roll_relative_error']:.2f} %, "
              f"{100 * b['identified_N_roll_relative_error']:.2f} %", ident_ok),
        energy_claim,
    ]


def _energy_claim(cfg: AphiConfig, s: dict[str, Any], b: dict[str, Any], st: str,
                  paper: str) -> Claim:
    residuals = [s["energy_balance_residual"], b["energy_balance_residual"]]
    energy: bool | None = None if None in residuals else max(residuals) < 1e-2
    return Claim(st, paper,
                 f"relative energy-balance residual: small {_fmt_e(s, s)}, big {_fmt_e(b, b)} "
                 f"(zero-order hold at {cfg.rates.control_hz:g} Hz)"
                 + ("" if energy is not None else
                    f"; not measured: {s.get('not_measured', {}).get('energy_balance_residual')}"),
                 energy)


def _compensation_claims(cfg: AphiConfig, metrics: dict[str, Any]) -> list[Claim]:
    """With the rotor model: per compensation, whether the commanded inertia, the settling and
    the energy balance of the ideal stack are recovered on the motors (the issue's targets:
    N within ``N_tolerance``, big-N settling within 15 % of the ideal stack, residual <= 2 %)."""
    comp = metrics["compensation"]
    ideal = comp["ideal stack"]
    tau = cfg.vehicle.rotors.tau_motor_s
    out = []
    for m, cases in comp.items():
        if m == "ideal stack":
            continue
        st = (f"[rotors, {tau * 1e3:g} ms motors, compensation {m}] the commanded N, the "
              "settling and the energy balance of the ideal stack are recovered")
        paper = "Sec. 2.3 / 4.4 (the paper's robot showed them in flight)"
        if any(c.get("status") != "ok" for c in cases.values()):
            bad = next(n for n, c in cases.items() if c.get("status") != "ok")
            out.append(Claim(st, paper, f"the {bad} case did not run: "
                             f"{cases[bad].get('status')}", False))
            continue
        s, b = cases["small"], cases["big"]
        errs = [s["identified_N_relative_error"], b["identified_N_relative_error"]]
        roll = [s.get("identified_N_roll_relative_error"),
                b.get("identified_N_roll_relative_error")]
        res = [s["energy_balance_residual"], b["energy_balance_residual"]]
        ib = ideal["big"].get("settling_time_s")
        bs = b["settling_time_s"]
        settle_ok = bs is not None and ib is not None and abs(bs - ib) <= 0.15 * ib
        tol = cfg.experiments.hover_push.N_tolerance
        holds = bool(None not in errs + roll and max(errs + roll) < tol and settle_ok
                     and None not in res and max(res) <= 0.02)
        out.append(Claim(st, paper,
                         f"identified N_yy error small {100 * errs[0]:.1f} %, big "
                         f"{100 * errs[1]:.1f} %, N_xx {percent_text(roll[0])}, "
                         f"{percent_text(roll[1])} (target < {100 * tol:g} %); big-N settling "
                         f"{_fmt_s(bs)} vs {_fmt_s(ib)} on the ideal stack (target within 15 "
                         f"%); energy residual {_fmt_e(s, b)} (target <= 2 %); holds up to "
                         f"tau = {_fmt_tau(metrics['holds_up_to_tau_s'].get(m))} in the lag "
                         "scan", holds))
    return out


def _fmt_tau(v: float | None) -> str:
    return "none of the scanned values" if v is None else f"{v * 1e3:g} ms"


def _lag_figure(cfg: AphiConfig, metrics: dict[str, Any], out_dir: Path) -> str:
    """Identified-N error and big-N settling against the motor time constant, per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scan = metrics["motor_lag_scan"]
    ideal_big = metrics["compensation"]["ideal stack"]["big"].get("settling_time_s")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    styles = {"none": ("tab:red", "o"), "inverse_model": ("tab:blue", "s"),
              "rotor_speed_feedback": ("tab:green", "^")}
    for m in dict.fromkeys(r["method"] for r in scan):
        rows = sorted((r for r in scan if r["method"] == m), key=lambda r: r["tau_motor_s"])
        color, mk = styles.get(m, ("k", "x"))
        tau = np.array([r["tau_motor_s"] for r in rows]) * 1e3
        for case, ls in (("small", "--"), ("big", "-")):
            err = [np.nan if r[f"{case}_identified_N_relative_error"] is None else
                   100 * r[f"{case}_identified_N_relative_error"] for r in rows]
            axes[0].plot(tau, err, ls, marker=mk, color=color, label=f"{m}, {case} N")
        st = [np.nan if r["big_settling_time_s"] is None else r["big_settling_time_s"]
              for r in rows]
        axes[1].plot(tau, st, "-", marker=mk, color=color, label=m)
    axes[0].axhline(5.0, color="0.5", lw=0.8, ls=":")
    axes[0].set_xlabel("motor time constant tau (ms)")
    axes[0].set_ylabel("identified N_yy error (%)")
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=7)
    if ideal_big is not None:
        axes[1].axhspan(0.85 * ideal_big, 1.15 * ideal_big, color="0.9",
                        label="ideal stack +- 15 %")
    axes[1].set_xlabel("motor time constant tau (ms)")
    axes[1].set_ylabel("big-N pitch settling (s); missing: not settled / diverged")
    axes[1].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("Realistic stack: motor lag against the commanded inertia, per compensation")
    fig.tight_layout()
    fig.savefig(out_dir / "motor_lag_scan.png", dpi=110)
    plt.close(fig)
    return "motor_lag_scan.png"


def _animation(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path,
               progress: Progress) -> str:
    """The animated side view of both cases (``hover_push.gif``)."""
    from aphi.report.animation import side_view_animation

    side_view_animation(logs, out_dir / "hover_push.gif", cfg.vehicle.rotors.arm_m,
                        cfg.vehicle.tool.tip_body_m, frame_s=0.1,
                        title="hover-push: side view (small and big N)",
                        progress=lambda f: progress("animation", 0.9 + 0.09 * f))
    return "hover_push.gif"


def _fmt_rate(v: float | None) -> str:
    return "no hover" if v is None else f"{v:+.2g} 1/s"


def _err_text(row: dict[str, Any], case: str) -> str:
    if row[f"{case}_status"] != "ok":
        return f"{case} diverged ({row[f'{case}_status']})"
    errs = _n_errors(row, case)
    assert errs is not None
    return f"{case} {100 * errs[0]:.1f} / {100 * errs[1]:.1f} %"


def _robustness_claims(cfg: AphiConfig, metrics: dict[str, Any]) -> list[Claim]:
    """With the rotor model: the lag scan's misses explained by the rotors' authority, the
    inertia scan against its eigenvalue prediction, and the heavier vehicle."""
    hp = cfg.experiments.hover_push
    tol = hp.N_tolerance
    method = cfg.actuator_compensation.method
    tau = cfg.vehicle.rotors.tau_motor_s
    paper = "Sec. 2.3, eq. (28) on real rotors (not in the paper: issue 21's robustness)"
    out = []
    lo, hi = hp.authority_rotor_range_radps
    rows = metrics["authority_scan"]
    st = ("[rotors] where the lag scan misses the commanded N with the compensation on, the "
          "rotors' speed range is the limit: with a wider range the same points hold it")
    # a compensated miss (or divergence) the rotors' range did not cut is not explained by it
    uncut = [f"{r['method']} {1e3 * r['tau_motor_s']:g} ms {c}"
             for r in metrics.get("motor_lag_scan") or [] if r["method"] != "none"
             for c in ("small", "big")
             if not _holds_n(r, c, tol)
             and not (r.get(f"{c}_compensation_cut_fraction") or 0.0) > 0.0]
    if uncut:
        out.append(Claim(st, paper, "missed without a cut command (not the rotors' range): "
                         + ", ".join(uncut), False))
    elif not rows:
        out.append(Claim(st, paper, "not tested: no compensated point of the lag scan misses "
                         f"{100 * tol:g} % while its command is cut", None))
    else:
        ok = all(_holds_n(r, c, tol) for r in rows for c in ("small", "big"))
        txt = "; ".join(f"{r['method']} {1e3 * r['tau_motor_s']:g} ms: "
                        + ", ".join(_err_text(r, c) for c in ("small", "big"))
                        for r in rows)
        out.append(Claim(st, paper, f"with rotors {lo:g}-{hi:g} rad/s (pitch / roll, target < "
                         f"{100 * tol:g} %): {txt}", ok))
    scan = metrics["inertia_scan"]
    st = (f"[rotors, {tau * 1e3:g} ms motors, compensation {method}] every N of the inertia "
          "scan that the loop's eigenvalues about hover call stable holds the commanded N (the "
          "points called unstable are reported, not judged: a slow mode need not show in one "
          "run)")
    stable = [r for r in scan if r["small_predicted_stable"]]
    flagged = [r for r in scan if not r["small_predicted_stable"]]
    ok_stable = all(_holds_n(r, "small", tol) for r in stable)
    txt = ", ".join(f"N {r['N_roll_pitch']:g}: {_err_text(r, 'small')} (predicted "
                    f"{'stable' if r['small_predicted_stable'] else 'unstable'}, "
                    f"{_fmt_rate(r['small_least_stable_rate_per_s'])})" for r in scan)
    out.append(Claim(st, paper, f"pitch / roll error (target < {100 * tol:g} %): {txt}; "
                     f"{len(flagged)} of {len(scan)} flagged unstable",
                     ok_stable if stable else None))
    out.append(_mismatch_claim(cfg, metrics["mismatch_scan"]))
    matched = [r for r in metrics["mismatch_scan"] if r.get("matched_down")
               and r["method"] == method and r["rotor_speed_source"] == "model"]
    if matched:
        r = matched[0]
        st = (f"[rotors, compensation {method}] on a plant that spins up in "
              f"{1e3 * r['plant_tau_up_s']:g} ms and down in {1e3 * r['plant_tau_down_s']:g} ms, "
              "with a model that knows it, the commanded N is held on both axes, both cases")
        ok = all(_holds_n(r, c, tol) for c in ("small", "big"))
        out.append(Claim(st, paper, f"pitch / roll error (target < {100 * tol:g} %): "
                         + ", ".join(_err_text(r, c) for c in ("small", "big")), ok))
    hv = metrics["heavy_vehicle"]
    st = (f"[rotors, compensation {method}] a vehicle {hp.heavy_vehicle_factor:g}x heavier "
          "(mass, inertia, m_d) holds the commanded N on both axes, both cases")
    ok = all(_holds_n(hv, c, tol) for c in ("small", "big"))
    pred = "stable" if hv["small_predicted_stable"] and hv["big_predicted_stable"] else \
        "unstable"
    out.append(Claim(st, paper, f"pitch / roll error (target < {100 * tol:g} %): "
                     + ", ".join(_err_text(hv, c) for c in ("small", "big"))
                     + f"; predicted {pred}", ok))
    return out


def _mismatch_claim(cfg: AphiConfig, rows: list[dict[str, Any]]) -> Claim:
    """Every compensated row of the mismatch scan within ``1 +- mismatch_claim_error`` of the
    true motor constant: not diverged, and its identified-N error (the larger of roll and
    pitch, per case) not above ``none``'s on the same plant."""
    hp = cfg.experiments.hover_push
    err = hp.mismatch_claim_error
    st = (f"[rotors] with the controller's motor model off by up to {100 * err:.0f} %, and "
          "on a plant that spins down slower than up, no compensation is worse than none on "
          "the same motors or diverges")
    paper = "Sec. 2.3 on real rotors (not in the paper: issue 21's robustness)"
    none = {(r["plant_tau_up_s"], r["plant_tau_down_s"]): r for r in rows
            if r["method"] == "none"}
    bad: list[str] = []
    n, worst = 0, None
    for r in rows:
        if r["method"] == "none" or abs(r["tau_hat_ratio"] - 1.0) > err + 1e-9:
            continue
        ref = none.get((r["plant_tau_up_s"], r["plant_tau_down_s"]))
        label = (f"{r['method']} ({r['rotor_speed_source']}) x{r['tau_hat_ratio']:g} on "
                 f"{1e3 * r['plant_tau_up_s']:g}/{1e3 * r['plant_tau_down_s']:g} ms")
        for c in ("small", "big"):
            n += 1
            errs = _n_errors(r, c)
            if r[f"{c}_status"] != "ok" or errs is None:
                bad.append(f"{label} {c}: diverged")
                continue
            worst = max(errs) if worst is None else max(worst, *errs)
            if ref is None or ref[f"{c}_status"] != "ok":
                continue                  # none diverged there: the compensation is better
            ref_errs = _n_errors(ref, c)
            if ref_errs is not None and max(errs) > max(ref_errs):
                bad.append(f"{label} {c}: {100 * max(errs):.1f} % vs none "
                           f"{100 * max(ref_errs):.1f} %")
    if n == 0:
        return Claim(st, paper, "not tested: no compensated row of the scan within "
                     f"{100 * err:.0f} % of the true motor constant", None)
    txt = (f"{n} case rows checked; largest N error (roll or pitch) "
           f"{percent_text(worst)}; none on the same motors: "
           + ", ".join(f"{1e3 * k[0]:g}/{1e3 * k[1]:g} ms "
                       + "/".join("diverged" if v[f"{c}_status"] != "ok" else
                                  f"{100 * max(_n_errors(v, c) or [0.0]):.1f} %"
                                  for c in ("small", "big"))
                       for k, v in none.items()))
    if bad:
        return Claim(st, paper, txt + "; worse or diverged: " + "; ".join(bad), False)
    return Claim(st, paper, txt, True)
