"""Hover-push's scans: the damping, the motor lag, the motor-model mismatch, the rotors'
authority, the commanded inertia, a heavier vehicle and the compensation methods, each a batch
of the cases."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig
from aphi.control.actuator_compensation import SAT_COMP
from aphi.experiments.hover_push.cases import (
    PITCH,
    ROLL,
    case_configs,
    case_metrics,
    push_window,
    scenario,
)
from aphi.experiments.metrics import (
    energy_balance,
    identify_axis,
    settling_time,
)
from aphi.sim.simulator import (
    simulate_batches,
)


def scan_cases(cfg: AphiConfig, points: list[dict[str, Any]],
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

    return scan_cases(cfg, [{"K_bar_R_factor": f} for f in cfg.experiments.hover_push.damping_scan],
                 scale)


def _compensations(cfg: AphiConfig) -> list[str]:
    return list(cfg.experiments.hover_push.compensation_scan)


def motor_lag_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """With the rotor model on: both cases for each motor time constant of the scan and each
    actuator compensation (the controller's model follows the plant's lag)."""

    return scan_cases(cfg, [{"tau_motor_s": tau, "method": m}
                       for m in _compensations(cfg)
                       for tau in cfg.experiments.hover_push.motor_lag_scan_s], set_motor_lag)


def set_motor_lag(c: AphiConfig, point: dict[str, Any]) -> None:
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
    return scan_cases(cfg, points, mismatch)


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
        set_motor_lag(c, point)
        set_path(c, "vehicle.rotors.omega_min_radps", point["omega_min_radps"])
        set_path(c, "vehicle.rotors.omega_max_radps", point["omega_max_radps"])

    return scan_cases(cfg, points, widen)


def inertia_scan(cfg: AphiConfig) -> list[dict[str, Any]]:
    """With the rotor model on: the small case with ``N`` of roll and pitch set to each value
    of ``inertia_scan`` (the configured compensation and motors), each point's loop
    eigenvalues about hover computed before it flies (``small_predicted_stable``)."""

    def inertia(c: AphiConfig, point: dict[str, Any]) -> None:
        N = np.array(c.idapbc.N, dtype=float)
        N[ROLL, ROLL] = N[PITCH, PITCH] = point["N_roll_pitch"]
        set_path(c, "idapbc.N", N)

    return scan_cases(cfg, [{"N_roll_pitch": n} for n in cfg.experiments.hover_push.inertia_scan],
                 inertia, cases=("small",), predict=True)


def heavy_vehicle(cfg: AphiConfig) -> dict[str, Any]:
    """With the rotor model on: both cases on a vehicle ``heavy_vehicle_factor`` times heavier
    (mass, inertia and ``m_d`` scaled; rotors, gains and ``N`` kept), predicted and flown."""
    f = cfg.experiments.hover_push.heavy_vehicle_factor

    def heavier(c: AphiConfig, point: dict[str, Any]) -> None:
        set_path(c, "vehicle.m", f * c.vehicle.m)
        set_path(c, "vehicle.M_qr", f * np.asarray(c.vehicle.M_qr))
        set_path(c, "idapbc.m_d", f * c.idapbc.m_d)

    return scan_cases(cfg, [{"mass_factor": f}], heavier, predict=True)[0]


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
