"""The ceiling experiment's cross-check: the built-in contact model against MuJoCo.

Both engines run the same controller (the one compiled control step), the same scenario and
inputs; MuJoCo's contact parameters are mapped from the built-in law
(:func:`aphi.sim.mujoco_backend.mujoco_contact_parameters`). Checks, each with its target
(:data:`TARGETS`):

* **static press**: the tool held against the flat ceiling at the pressing force, with the
  tracker's contact-torque feed-forward so that the tip stays where it was put; the mean
  normal force and the penetration depth over the last second (the depth checks the mapped
  stiffness; the force is statics);
* **flat slide**: the big-``N`` case on the profile without dent and bulge, at the slide
  speed (contact-loss fraction, normal-force mean and std);
* **full profile**, big ``N``: the contact-loss fraction within 3 percentage points, the
  normal-force mean within 5 % and its std within 30 %;
* **full profile**, small ``N``: the finding (small ``N`` loses contact more than big ``N``)
  in both engines, and each engine's loss fraction converged in its time step (halving it
  changes it by less than 0.02);
* **free flight**: the hover-push without contact for 5 s at matched steps: position within
  1 mm and attitude within 1 mrad.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig
from aphi.experiments.ceiling.scenario import (
    case_configs,
    ceiling_metrics,
    ceiling_scenario,
    phases,
)
from aphi.sim.log import SimLog
from aphi.sim.simulator import Scenario, simulate_batch

__all__ = ["TARGETS", "cross_check", "flat_config", "free_flight", "static_press_scenario"]

TARGETS = {
    "static_force_rel": 0.02,
    "static_depth_rel": 0.02,
    "loss_pp": 0.03,
    "mean_rel": 0.05,
    "std_rel": 0.30,
    "step_convergence": 0.02,
    "free_flight_position_m": 1.0e-3,
    "free_flight_attitude_rad": 1.0e-3,
}
"""The agreement each check must reach."""

FREE_FLIGHT_S = 5.0
PRESS_HOLD_S = 3.0


def _mujoco(cfg: AphiConfig) -> AphiConfig:
    c = cfg.model_copy(deep=True)
    set_path(c, "physics", "mujoco")
    return c


def _run(cfg: AphiConfig, scenario: Scenario) -> SimLog | None:
    """The run's log, or None if it diverged (its comparisons are then "not tested")."""
    from aphi.sim.simulator import SimulationError

    try:
        if cfg.physics == "mujoco":
            from aphi.sim.mujoco_backend import simulate_mujoco

            return simulate_mujoco(cfg, scenario)
        log = simulate_batch([cfg], [scenario], raise_on_failure=False)[0]
    except SimulationError:
        return None
    return log if log.status == "ok" else None


class NotMeasured(dict):  # type: ignore[type-arg]
    """The metrics of a run that diverged: its status, and None for every metric."""

    def __missing__(self, key: str) -> None:
        return None


def diverged_metrics(message: str, stopped_at_s: float) -> NotMeasured:
    """:class:`NotMeasured` with the reason."""
    return NotMeasured(status=message, stopped_at_s=stopped_at_s)


def _metrics(cfg: AphiConfig, log: SimLog | None) -> dict[str, Any]:

    return diverged_metrics("diverged", 0.0) if log is None else ceiling_metrics(cfg, log)


def flat_config(cfg: AphiConfig) -> AphiConfig:
    """``cfg`` with the ceiling's dent and bulge removed (a flat ceiling)."""
    c = cfg.model_copy(deep=True)
    s = c.experiments.ceiling.surface
    if s.table is not None:
        prof = s.profile()
        set_path(c, "experiments.ceiling.surface.table",
                 [[float(prof[0, 0]), float(prof[0, 1])], [float(prof[-1, 0]), float(prof[0, 1])]])
    else:
        set_path(c, "experiments.ceiling.surface.dent_depth_m", 0.0)
        set_path(c, "experiments.ceiling.surface.bulge_height_m", 0.0)
    return c


def static_press_scenario(cfg: AphiConfig) -> Scenario:
    """Approach the flat start of the ceiling and hold the pressing force
    (``approach_s`` + ``settle_s`` + :data:`PRESS_HOLD_S`)."""

    sc = ceiling_scenario(cfg)
    ph = phases(cfg)
    ref = np.asarray(sc.reference, dtype=float)[:3].copy()
    end = ph["slide_start"] + PRESS_HOLD_S
    ref = np.vstack([ref, ref[-1]])
    ref[-1, 0] = end
    return Scenario(reference=ref, duration_s=end, ceiling=sc.ceiling)


def _press_stats(log: SimLog | None, t_from: float) -> tuple[float | None, float | None]:
    if log is None:
        return None, None
    w = log.t >= t_from
    return float(log["f_normal"][w].mean()), float(log["penetration"][w].mean())


def free_flight(cfg: AphiConfig) -> dict[str, Any]:
    """The hover-push (its push, no contact) for :data:`FREE_FLIGHT_S` in both engines: the
    largest position (m) and attitude (rad) differences."""
    sc = Scenario.hover(cfg, FREE_FLIGHT_S, wrenches=cfg.experiments.hover_push.push)
    b, m = _run(cfg, sc), _run(_mujoco(cfg), sc)
    if b is None or m is None:
        return {"position_max_diff_m": None, "attitude_max_diff_rad": None}
    n = min(len(b), len(m))
    dp = float(np.abs(b["p"][:n] - m["p"][:n]).max())
    de = float(np.abs(b["eta"][:n] - m["eta"][:n]).max())
    return {"position_max_diff_m": dp, "attitude_max_diff_rad": de,
            "holds": bool(dp <= TARGETS["free_flight_position_m"]
                          and de <= TARGETS["free_flight_attitude_rad"])}


def _rel(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    return abs(b - a) / max(abs(a), 1e-12)


def _row(check: str, quantity: str, builtin: float | None, mujoco: float | None,
         diff: float | None, target: str, holds: bool | None) -> dict[str, Any]:
    return {"check": check, "quantity": quantity, "builtin": builtin, "mujoco": mujoco,
            "difference": diff, "target": target, "holds": holds,
            "status": {True: "holds", False: "does not hold", None: "not tested"}[holds]}


def cross_check(cfg: AphiConfig, full: dict[str, dict[str, Any]],
                mujoco_full: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The cross-check table: one row per quantity, with both engines' values, their
    difference, the target and whether it holds. ``full`` / ``mujoco_full``: the ceiling
    metrics of both cases (``small``, ``big``) on the full profile in each engine."""

    rows: list[dict[str, Any]] = []
    cases = case_configs(cfg)
    big = cases["big"]

    # static press, on the flat ceiling and with the tracker's contact-torque feed-forward:
    # without it the press at the lever arm moves the vehicle half a metre sideways, into the
    # dent's slope on the full profile or off the edge of a flat one
    flat = flat_config(big)
    press = flat.model_copy(deep=True)
    set_path(press, "tracker.contact_torque_feedforward", True)
    sc = static_press_scenario(press)
    t_from = phases(press)["slide_start"] + PRESS_HOLD_S - 1.0
    fb, db = _press_stats(_run(press, sc), t_from)
    fm, dm = _press_stats(_run(_mujoco(press), sc), t_from)
    for q, a, b, tgt in (("normal force (N)", fb, fm, "static_force_rel"),
                         ("penetration (m)", db, dm, "static_depth_rel")):
        r = _rel(a, b)
        rows.append(_row("static press", q, a, b, r, f"within {TARGETS[tgt]:.0%}",
                         None if r is None else bool(r <= TARGETS[tgt])))

    # flat slide, big N

    mb = _metrics(flat, _run(flat, ceiling_scenario(flat)))
    mm = _metrics(_mujoco(flat), _run(_mujoco(flat), ceiling_scenario(flat)))
    rows += _contact_rows("flat slide, big N", mb, mm)
    rows += _contact_rows("full profile, big N", full["big"], mujoco_full["big"])

    # small N: the direction of the finding and the time-step convergence
    s_b, s_m = full["small"]["contact_loss_fraction"], mujoco_full["small"]["contact_loss_fraction"]
    b_b, b_m = full["big"]["contact_loss_fraction"], mujoco_full["big"]["contact_loss_fraction"]
    same = None if None in (s_b, s_m, b_b, b_m) else bool(s_b > b_b and s_m > b_m)
    rows.append(_row("full profile, small N", "loss fraction (small N loses more than big N "
                     "in both)", s_b, s_m, None, "same direction", same))
    small = cases["small"]
    fine = small.model_copy(deep=True)
    set_path(fine, "rates.physics_hz", 2.0 * small.rates.physics_hz)
    for engine, c_fine, coarse in (("builtin", fine, s_b), ("mujoco", _mujoco(fine), s_m)):
        f = _metrics(c_fine, _run(c_fine, ceiling_scenario(c_fine)))["contact_loss_fraction"]
        d = None if f is None or coarse is None else abs(f - coarse)
        rows.append(_row("full profile, small N", f"{engine}: loss fraction at half the time "
                         "step", coarse if engine == "builtin" else None,
                         coarse if engine == "mujoco" else None, d,
                         f"changes by < {TARGETS['step_convergence']}",
                         None if d is None else bool(d < TARGETS["step_convergence"])))
        rows[-1]["quantity"] += f" ({f if f is None else round(f, 4)})"

    # free flight
    ff = free_flight(cfg)
    for q, key, tgt, text in (("max position difference (m)", "position_max_diff_m",
                               "free_flight_position_m", "<= 1 mm"),
                              ("max attitude difference (rad)", "attitude_max_diff_rad",
                               "free_flight_attitude_rad", "<= 1 mrad")):
        v = ff[key]
        rows.append(_row("free flight (hover-push, 5 s)", q, None, None, v, text,
                         None if v is None else bool(v <= TARGETS[tgt])))
    for row in rows:
        if row["holds"] is None and "reason" not in row:
            row["reason"] = "a run diverged or measured nothing"
    return rows


def _contact_rows(check: str, b: dict[str, Any], m: dict[str, Any]) -> list[dict[str, Any]]:
    lb, lm = b["contact_loss_fraction"], m["contact_loss_fraction"]
    dl = None if lb is None or lm is None else abs(lm - lb)
    out = [_row(check, "contact-loss fraction", lb, lm, dl, "within 3 pp",
                None if dl is None else bool(dl <= TARGETS["loss_pp"]))]
    for q, key, tgt in (("normal-force mean (N)", "normal_force_mean_N", "mean_rel"),
                        ("normal-force std (N)", "normal_force_std_N", "std_rel")):
        r = _rel(b[key], m[key])
        out.append(_row(check, q, b[key], m[key], r, f"within {TARGETS[tgt]:.0%}",
                        None if r is None else bool(r <= TARGETS[tgt])))
    return out
