"""Hover-push's cases (the paper's two inertias), its scenario, the checks before it flies and
the metrics of one case."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.experiments.metrics import (
    energy_balance,
    identify_axis,
    settling_time,
    stack_metrics,
)
from aphi.experiments.settings import ExperimentSettings, Requirement, inertia_cases
from aphi.sim.log import SimLog
from aphi.sim.simulator import (
    Scenario,
    check_run_size,
)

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
