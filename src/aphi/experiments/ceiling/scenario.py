"""The ceiling experiment's model: its settings, its two cases, the scenario (approach, press,
slide, release) and the metrics of a run (:mod:`aphi.experiments.ceiling` runs it and judges
the claims; :mod:`aphi.experiments.ceiling.cross_check` flies the same cases in MuJoCo).
Both import from here, so neither imports the other."""

from __future__ import annotations

from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.experiments.metrics import corner_jump_ratio, stack_metrics
from aphi.experiments.settings import ExperimentSettings, ModelSetting, inertia_cases
from aphi.model.frames import rotations_zyx
from aphi.sim.log import SimLog
from aphi.sim.simulator import Scenario

__all__ = ["CONTACT_METRICS", "SETTINGS", "case_configs", "ceiling_metrics", "ceiling_scenario",
           "phases", "press_and_slide_geometry", "tool_tip"]

SETTINGS = ExperimentSettings(
    "ceiling", "ceiling",
    model=(ModelSetting("rates.physics_hz", "physics_hz"),
           ModelSetting("sensing.wrench_source", "wrench_source"),
           ModelSetting("contact.reference_normal_force_N", "press_force_N"),
           ModelSetting("tracker.K_i_pos", "tracker_K_i_pos"),
           ModelSetting("tracker.integral_limit_mps2", "tracker_integral_limit_mps2")),
    per_case=(("idapbc.N", "experiments.ceiling.N_small and N_big"),),
)


def case_configs(cfg: AphiConfig) -> dict[str, AphiConfig]:
    """The two cases of Fig. 8, everything equal but ``N``, on the model with this
    experiment's settings (:data:`SETTINGS`: physics rate, wrench source, tracker integral
    action; a user's explicit model setting wins)."""
    base = SETTINGS.resolve(cfg)
    return inertia_cases(base, base.experiments.ceiling.N_small, base.experiments.ceiling.N_big)


def phases(cfg: AphiConfig) -> dict[str, float]:
    """Times (s) of the scenario: approach end, slide start, slide end, run end."""
    e = cfg.experiments.ceiling
    x0, x1 = _slide_x(cfg)
    t1 = e.approach_s
    t2 = t1 + e.settle_s
    t3 = t2 + (x1 - x0) / e.slide_speed_mps
    return {"approach_end": t1, "slide_start": t2, "slide_end": t3, "end": t3 + e.settle_s}


def _features_end(cfg: AphiConfig) -> float:
    """x (m) the tool tip must pass for the slide to have crossed the dent and the bulge."""
    s = cfg.experiments.ceiling.surface
    if s.table is not None:
        return float(_slide_x(cfg)[1]) - 0.05
    ends = [c + w / 2 for c, w in ((s.dent_center_m, s.dent_width_m),
                                   (s.bulge_center_m, s.bulge_width_m)) if w > 0]
    return (max(ends) if ends else float(_slide_x(cfg)[1]) - 0.05) + 0.02


def _slide_x(cfg: AphiConfig) -> tuple[float, float]:
    """Tool-tip x at the start and the end of the slide."""
    e = cfg.experiments.ceiling
    prof = e.surface.profile()
    x0, x1 = prof[0, 0] + e.margin_m, prof[-1, 0] - e.margin_m
    if x1 <= x0:
        raise ValueError("experiments.ceiling.margin_m leaves no ceiling to slide along")
    return x0, x1


def ceiling_scenario(cfg: AphiConfig) -> Scenario:
    """Approach, press, slide and settle, with the reference for the CoM (tool tip offset)."""
    e = cfg.experiments.ceiling
    prof = e.surface.profile()
    r = cfg.vehicle.tool.tip_body_m
    x0, x1 = _slide_x(cfg)
    z_contact = float(np.interp(x0, prof[:, 0], prof[:, 1])) - r[2]     # CoM z at touch
    ph = phases(cfg)
    cx0, cx1 = x0 - r[0], x1 - r[0]
    y = -r[1]
    ref = np.array([
        [0.0, cx0, y, z_contact + e.approach_below_m, 0.0],
        [ph["approach_end"], cx0, y, z_contact, e.press_force_N],
        [ph["slide_start"], cx0, y, z_contact, e.press_force_N],
        [ph["slide_end"], cx1, y, z_contact, e.press_force_N],
        [ph["end"], cx1, y, z_contact + e.approach_below_m, 0.0],     # release and descend
    ])
    tip_x = ref[:, 1] + r[0]
    if tip_x.min() < prof[0, 0] or tip_x.max() > prof[-1, 0]:
        raise ValueError("the reference drives the tool tip outside the ceiling profile "
                         f"([{prof[0, 0]:.3f}, {prof[-1, 0]:.3f}] m)")
    return Scenario(reference=ref, duration_s=ph["end"], ceiling=prof)


CONTACT_METRICS = ("contact_loss_fraction", "n_contact_losses", "normal_force_mean_N",
                   "normal_force_std_N", "normal_force_min_N", "normal_force_p1_N",
                   "ft_normal_force_mean_N", "ft_normal_force_std_N", "z_std_m",
                   "roll_std_rad", "pitch_std_rad", "max_penetration_m")


def tool_tip(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    """``(n, 3)`` world position of the tool tip, ``p + R(eta) r_tip``."""
    R = rotations_zyx(log["eta"])
    return log["p"] + np.einsum("kij,j->ki", R, cfg.vehicle.tool.tip_body_m)


def press_and_slide_geometry(cfg: AphiConfig, log: SimLog) -> dict[str, float | None]:
    """Where the tip goes while it should not move: ``press_tip_drift_m``, the largest
    horizontal distance of the tool tip from where it was at the end of the approach, over the
    static press (end of the approach to the start of the slide), and
    ``slide_lateral_excursion_m``, the largest ``|y_tip - y_tip,ref|`` over the slide (across
    its direction; the reference's tip is the CoM reference plus the level tool offset) and
    ``slide_yaw_max_rad``, the largest ``|psi - psi*|`` over the slide."""
    ph = phases(cfg)
    t = log.t
    tip = tool_tip(cfg, log)
    press = (t >= ph["approach_end"]) & (t <= ph["slide_start"])
    slide = (t >= ph["slide_start"]) & (t <= ph["slide_end"])
    out: dict[str, float | None] = dict.fromkeys(
        ("press_tip_drift_m", "slide_lateral_excursion_m", "slide_yaw_max_rad"))
    if np.any(press):
        d = tip[press, :2] - tip[press, :2][0]
        out["press_tip_drift_m"] = float(np.sqrt((d ** 2).sum(axis=1)).max())
    if np.any(slide):
        y_ref = log["p_d"][slide, 1] + cfg.vehicle.tool.tip_body_m[1]
        out["slide_lateral_excursion_m"] = float(np.abs(tip[slide, 1] - y_ref).max())
        out["slide_yaw_max_rad"] = float(np.abs(log["eta"][slide, 2]
                                                - cfg.tracker.psi_star_rad).max())
    return out


def ceiling_metrics(cfg: AphiConfig, log: SimLog) -> dict[str, Any]:
    """Metrics of one case over the sliding phase (from the first touch); the contact
    metrics are None, with the reason in ``not_measured``, if the tool never touched the
    ceiling before the end of the slide."""
    ph = phases(cfg)
    t = log.t
    contact = log["penetration"] > 0.0
    touched = np.nonzero(contact & (t <= ph["slide_end"]))[0]
    tip_x = (log["p"][:, 0] + cfg.vehicle.tool.tip_body_m[0])[t >= ph["slide_start"]]
    out: dict[str, Any] = {
        "slide_completed": bool(tip_x.size and tip_x.max() >= _features_end(cfg)),
        "N": np.asarray(cfg.idapbc.N).tolist(),
        "first_touch_s": float(t[touched[0]]) if touched.size else None,
        **press_and_slide_geometry(cfg, log),
        **stack_metrics(cfg, log),
    }
    if cfg.vehicle.rotors.enabled:
        # the reference's corners: the press, the slide's start and end
        corners = [ph["approach_end"], ph["slide_start"], ph["slide_end"]]
        out["corner_jump_ratio"] = corner_jump_ratio(log, corners)
        out["corner_law_jump_ratio"] = corner_jump_ratio(log, corners, "omega_des")
    win = (t >= max(ph["slide_start"], float(t[touched[0]]) if touched.size else np.inf)) \
        & (t <= ph["slide_end"])
    if not np.any(win):
        why = ("the tool never touched the ceiling before the end of the slide" if
               not touched.size else "no logged sample between the first touch and the end "
               "of the slide")
        out.update(dict.fromkeys(CONTACT_METRICS))
        out["not_measured"] = dict.fromkeys(CONTACT_METRICS, why)
        return out
    c = contact[win]
    fn = log["f_normal"][win]
    ft_fz = log["ft_tip"][win, 2]
    eta = log["eta"][win]
    out.update({
        "contact_loss_fraction": float(1.0 - c.mean()),
        "n_contact_losses": _count_losses(c, max(1, round(0.005 * cfg.rates.control_hz))),
        "normal_force_mean_N": float(fn.mean()),
        "normal_force_std_N": float(fn.std()),
        "normal_force_min_N": float(fn.min()),
        "normal_force_p1_N": float(np.quantile(fn, 0.01)),
        "ft_normal_force_mean_N": float(ft_fz.mean()),
        "ft_normal_force_std_N": float(ft_fz.std()),
        "z_std_m": float(log["p"][win, 2].std()),
        "roll_std_rad": float(eta[:, 0].std()),
        "pitch_std_rad": float(eta[:, 1].std()),
        "max_penetration_m": float(log["penetration"][win].max()),
    })
    return out


def _count_losses(contact: np.ndarray, min_gap: int) -> int:
    """Number of lift-offs: runs of no contact that follow contact and last at least
    ``min_gap`` samples (5 ms); shorter gaps are chatter samples, counted in the loss fraction
    but not as losses."""
    on = np.flatnonzero(contact)
    if on.size == 0:
        return 0
    # the gaps between consecutive contact samples, and the one after the last
    gaps = np.diff(on) - 1
    tail = contact.shape[0] - 1 - on[-1]
    return int(np.count_nonzero(gaps >= min_gap)) + int(tail >= min_gap)
