"""Experiment ``variable-impedance``: the ceiling slide with the desired inertia switched on
contact, with and without an energy tank (:mod:`aphi.control.impedance`).

The ceiling experiment argues for a small ``N`` in free flight (agility) and a big one in
contact (a steady force). Here the vehicle approaches the ceiling with ``N_free``, switches to
``N_contact`` when the F/T pipeline's force passes ``contact_on_N``, slides along the profile
and switches back when it is released below ``contact_off_N``. Cases, on the ceiling's
scenario and model: ``fixed_small`` and ``fixed_big`` (no switching), ``switched`` (no tank),
``switched_tank`` (the tank of ``experiments.variable_impedance.tank``) and
``switched_starved_tank`` (a tank that starts at ``starved_initial_J`` and harvests nothing).

Metrics per case: the ceiling's contact metrics over the slide, the peak roll and pitch, the
energy balance (Proposition 2's residual, the switching work ``W_switch``, the residual with
the switching booked, and with a tank the extended balance of ``H_d + T`` and the tank's
figures), the mean blend over the slide.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.explicit import set_path
from aphi.config.models import AphiConfig
from aphi.config.stacks import with_stack
from aphi.experiments import hover_push as hover_exp
from aphi.experiments.ceiling import MIN_CONTACT_LOSS, ceiling_metrics, ceiling_scenario, phases
from aphi.experiments.ceiling import case_configs as ceiling_cases
from aphi.experiments.ceiling import preflight as ceiling_preflight
from aphi.experiments.metrics import energy_balance
from aphi.experiments.registry import Claim, ExperimentResult, Progress, register
from aphi.experiments.settings import ExperimentSettings, Requirement
from aphi.sim.log import SimLog
from aphi.sim.simulator import Scenario, simulate_batch

__all__ = ["CASES", "SETTINGS", "case_configs", "run_variable_impedance"]

SETTINGS = ExperimentSettings(
    "variable-impedance", "variable_impedance",
    per_case=(("idapbc.N", "experiments.variable_impedance.N_free and N_contact"),
              ("idapbc.schedule", "experiments.variable_impedance (N_contact, contact_on_N, "
                                  "contact_off_N, ramp_s)"),
              ("idapbc.tank", "experiments.variable_impedance.tank and starved_initial_J")),
    requires=(Requirement("physics", "builtin", "runs on the built-in physics only"),),
)

CASES = ("fixed_small", "fixed_big", "switched", "switched_tank", "switched_starved_tank",
         "switched_tank_rotors")
HOVER_CASES = {
    "hover_push_switched_tank_rotors": (None, False),
    "hover_push_switched_tank_rotors_uncompensated": ("none", False),
    "hover_push_starved_tank_rotors_uncompensated": ("none", True),
}
"""Hover-push cases on the rotor model: ``(actuator_compensation.method or None for the
stack's, starved tank)``."""
ROTOR_CASES = ("switched_tank_rotors", *HOVER_CASES)
"""The cases on the rotor model (true state), where the tank also pays the actuator port."""
BALANCE_BOUND = 0.01
"""How close (relative) the extended balance must close on the rotor model, the unpaid work
booked."""
PROP2_LEVEL = 2e-3
"""The relative residual Proposition 2's balance reaches with fixed gains (about 1e-3): the
level the extended balance must reach under switching."""


def case_configs(cfg: AphiConfig) -> dict[str, AphiConfig]:
    """The five cases on the ceiling's model (its physics rate, wrench source, tracker)."""
    e = cfg.experiments.variable_impedance
    base = ceiling_cases(SETTINGS.resolve(cfg))["small"]
    out: dict[str, AphiConfig] = {}
    for name in CASES:
        c = base.model_copy(deep=True)
        set_path(c, "idapbc.N", np.array(e.N_contact if name == "fixed_big" else e.N_free))
        if name.startswith("switched"):
            set_path(c, "idapbc.schedule.N_contact", np.array(e.N_contact))
            set_path(c, "idapbc.schedule.contact_on_N", e.contact_on_N)
            set_path(c, "idapbc.schedule.contact_off_N", e.contact_off_N)
            set_path(c, "idapbc.schedule.ramp_s", e.ramp_s)
            set_path(c, "idapbc.schedule.mode", "contact")
        if name in ("switched_tank", "switched_tank_rotors"):
            set_path(c, "idapbc.tank", e.tank.model_copy(update={"enabled": True}))
        if name == "switched_tank_rotors":
            c = _on_rotors(c)
        if name == "switched_starved_tank":
            set_path(c, "idapbc.tank", e.tank.model_copy(update={
                "enabled": True, "initial_J": e.starved_initial_J, "harvest_fraction": 0.0}))
        out[name] = c
    return out


def _on_rotors(c: AphiConfig) -> AphiConfig:
    """``c`` on the realistic stack's rotors and compensation, with the true state (the
    actuator port alone, not the state estimate)."""
    r = with_stack(c, "realistic")
    set_path(r, "sensing.state_source", "true")
    return r


def hover_push_case(cfg: AphiConfig, method: str | None = None, starved: bool = False
                    ) -> tuple[AphiConfig, Scenario]:
    """Hover-push's small case with the schedule (switched on by the push) and the tank, on
    the rotor model: switching where it is resolvable, not hidden in a touch. ``method``:
    the actuator compensation (None: the stack's); ``starved``: the tank of the
    ``switched_starved_tank`` case (``starved_initial_J``, no harvest)."""
    e = cfg.experiments.variable_impedance
    c = case_configs(cfg)["switched_starved_tank" if starved else "switched_tank"]
    h = hover_exp.case_configs(cfg)["small"]
    set_path(h, "idapbc.N", np.array(e.N_free))
    set_path(h, "idapbc.schedule", c.idapbc.schedule.model_copy(deep=True))
    set_path(h, "idapbc.tank", c.idapbc.tank.model_copy(deep=True))
    h = _on_rotors(h)
    if method is not None:
        set_path(h, "actuator_compensation.method", method)
    return h, hover_exp.scenario(h)


def preflight(cfg: AphiConfig) -> None:
    ceiling_preflight(cfg)
    for c in case_configs(cfg).values():
        ceiling_scenario(c)
    for method, starved in HOVER_CASES.values():
        hover_push_case(cfg, method, starved)


def case_metrics(cfg: AphiConfig, log: SimLog) -> dict[str, Any]:
    ph = phases(cfg)
    m = ceiling_metrics(cfg, log)
    slide = (log.t >= ph["slide_start"]) & (log.t <= ph["slide_end"])
    out = {k: m[k] for k in ("slide_completed", "first_touch_s", "contact_loss_fraction",
                             "n_contact_losses", "normal_force_mean_N", "normal_force_std_N",
                             "roll_std_rad", "pitch_std_rad")}
    out["peak_roll_pitch_rad"] = float(np.abs(log["eta"][:, :2]).max())
    out["blend_mean_over_slide"] = float(log["impedance_blend"][slide].mean())
    switched = np.nonzero(log["impedance_blend"] > 0.0)[0]
    out["first_switch_s"] = float(log.t[switched[0]]) if switched.size else None
    out["energy"] = energy_balance(log)
    return out


def hover_case_metrics(log: SimLog) -> dict[str, Any]:
    """The switched hover-push's energy balance, when it switched and the peak attitude."""
    switched = np.nonzero(log["impedance_blend"] > 0.0)[0]
    return {"status": log.status,
            "first_switch_s": float(log.t[switched[0]]) if switched.size else None,
            "blend_max": float(log["impedance_blend"].max()),
            "peak_roll_pitch_rad": float(np.abs(log["eta"][:, :2]).max()),
            "energy": energy_balance(log)}


def _rotor_claim(m: dict[str, dict[str, Any]]) -> Claim:
    """The tank meters the actuator port: the extended balance closes on the rotor model."""
    statement = ("On the rotor model the tank also pays the actuator port as the controller "
                 "meters it: the balance of H_d + T closes to "
                 f"{BALANCE_BOUND:.0%} with the unpaid work booked (ceiling slide; switched "
                 "hover-push compensated, uncompensated, and with a starved tank)")
    paper = "Prop. 2 on real rotors (energy tanks; not in the paper)"
    parts, values = [], []
    for name in ROTOR_CASES:
        en = m[name]["energy"]
        tk = en.get("tank", {})
        r = en.get("extended_residual_with_unpaid_relative")
        if r is None or "actuator_paid_J" not in tk:
            return Claim(statement, paper, f"not tested: {name} metered no actuator port",
                         None)
        values.append(r)
        parts.append(
            f"{name}: actuator port {en['actuator_port_J']:.3g} J (switching "
            f"{en.get('switching_work_J', 0.0):.3g} J), metered paid "
            f"{tk['actuator_paid_J']:.3g} J, refunded {tk['actuator_refunded_J']:.3g} J, "
            f"unpaid {tk['actuator_unpaid_J']:.3g} J; extended residual "
            f"{en['extended_residual_relative']:.2e}, {r:.2e} with the unpaid booked "
            f"(Prop. 2 alone {en['residual_relative']:.2e})")
    return Claim(statement, paper, "; ".join(parts), max(values) <= BALANCE_BOUND)


def _figure(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for name, log in logs.items():
        axes[0].plot(log.t, log["f_normal"], lw=0.8, label=name)
        axes[1].plot(log.t, log["N_diag"][:, 1], lw=1.0, label=name)
        if np.any(log["tank_J"] != 0.0):
            axes[2].plot(log.t, log["tank_J"], lw=1.0, label=f"{name}: tank")
        if np.any(log["W_switch"] != 0.0):
            axes[2].plot(log.t, log["W_switch"], lw=1.0, ls="--", label=f"{name}: W_switch")
    for ax, lab in zip(axes, ("normal contact force (N)", "N_yy (kg m^2)", "energy (J)"),
                       strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    axes[2].set_yscale("symlog", linthresh=1e-4)
    axes[2].set_xlabel("time (s)")
    fig.suptitle("Variable impedance on the ceiling: N switched on contact, with and without "
                 "an energy tank")
    fig.tight_layout()
    name = "variable_impedance.png"
    fig.savefig(out_dir / name, dpi=110)
    plt.close(fig)
    return name


def _claims(cfg: AphiConfig, m: dict[str, dict[str, Any]]) -> list[Claim]:
    e = cfg.experiments.variable_impedance
    sw, big, small = m["switched"], m["fixed_big"], m["fixed_small"]
    loss = [sw["contact_loss_fraction"], big["contact_loss_fraction"],
            small["contact_loss_fraction"]]
    claims = []
    if None in loss:
        keeps: bool | None = None
        meas = "not tested: a case never touched the ceiling before the end of the slide"
    elif loss[2] <= MIN_CONTACT_LOSS:
        keeps = None
        meas = (f"not tested: the fixed small N lost contact only {loss[2]:.1%} of the slide, "
                f"so no case shows the loss the switching should prevent (switched "
                f"{loss[0]:.1%}, fixed big N {loss[1]:.1%})")
    else:
        keeps = bool(loss[0] <= loss[1] + 0.02 and loss[0] < loss[2])
        meas = (f"contact lost {loss[0]:.1%} of the slide switched, {loss[1]:.1%} with a fixed "
                f"big N, {loss[2]:.1%} with a fixed small N; force std "
                f"{sw['normal_force_std_N']:.3f} / {big['normal_force_std_N']:.3f} / "
                f"{small['normal_force_std_N']:.3f} N")
    claims.append(Claim(
        "Switching from a small to a big N on contact keeps contact like a fixed big N",
        "Sec. 4.5 (argued, not tried in the paper)", meas, keeps))
    en = sw["energy"]
    w = en.get("switching_work_J")
    booked = en.get("residual_with_switching_relative")
    claims.append(Claim(
        "Without a tank the switching injects energy (W_switch) that Proposition 2's balance "
        "does not book",
        "Prop. 2 (fixed gains only)",
        (f"W_switch {w:.3g} J; Prop. 2 residual {en['residual_relative']:.2e} relative, "
         f"{booked:.2e} with W_switch booked as a port (fixed big N: "
         f"{big['energy']['residual_relative']:.2e}); the rest comes from the first touch, "
         "where the small N still in force chatters and the controller compensates a delayed "
         "F/T wrench: a wrench mismatch no controller-side meter can see")
        if w is not None and booked is not None else "not tested: the gains never switched",
        None if w is None or booked is None else bool(w > 0.0
                                                      and booked < en["residual_relative"])))
    tk = m["switched_tank"]["energy"]
    ext = tk.get("extended_residual_relative")
    if ext is None or booked is None:
        same: bool | None = None
        meas = "not tested: no tank or no switching"
    else:
        same = bool(abs(ext - booked) <= 0.05 * booked + 1e-9)
        meas = (f"extended residual {ext:.2e} relative against {booked:.2e} for Proposition 2 "
                f"with the switching booked ({'holds' if ext <= PROP2_LEVEL else 'not'} "
                f"within Proposition 2's fixed-gain level {PROP2_LEVEL:g}); tank "
                f"{tk['tank']['min_J']:.3g}..{tk['tank']['final_J']:.3g} J, paid "
                f"{tk['tank']['paid_J']:.3g} J, refunded {tk['tank']['refunded_J']:.3g} J, "
                f"harvested {tk['tank']['harvested_J']:.3g} J")
    claims.append(Claim(
        "With the tank the extended balance of H_d + T closes to the same residual as "
        "Proposition 2 with the switching booked",
        "energy tanks (Secchi, Stramigioli, Fantuzzi; Califano et al. 2022)", meas, same))
    st = m["switched_starved_tank"]
    se = st["energy"]
    starved_st = "A starved tank slows the switching instead of injecting energy"
    budget = e.starved_initial_J - e.tank.min_level_J
    if "tank" not in se:
        claims.append(Claim(starved_st, "energy tanks", "not tested: the tank never moved",
                            None))
    elif w is None or not sw["blend_mean_over_slide"] > 0.0:
        claims.append(Claim(starved_st, "energy tanks", "not tested: the schedule never "
                            "switched in the unlimited run, so there is no switching to slow",
                            None))
    elif se["tank"]["paid_J"] < 0.5 * budget:
        claims.append(Claim(starved_st, "energy tanks",
                            f"not tested: the starved tank paid {se['tank']['paid_J']:.3g} J "
                            f"of its {budget:.3g} J budget: it never ran low", None))
    elif abs(st["blend_mean_over_slide"] - sw["blend_mean_over_slide"]) < 1e-3:
        claims.append(Claim(starved_st, "energy tanks",
                            f"not tested: the starved run's mean blend over the slide "
                            f"({st['blend_mean_over_slide']:.3f}) equals the unlimited one's "
                            f"({sw['blend_mean_over_slide']:.3f}): a slowing, if any, is too "
                            f"short to show in it (paid {se['tank']['paid_J']:.3g} J of a "
                            f"{budget:.3g} J budget, + refunds {se['tank']['refunded_J']:.3g} "
                            "J)", None))
    else:
        ok = bool(se["tank"]["min_J"] >= e.tank.min_level_J - 1e-12
                  and se["tank"]["paid_J"] <= budget + se["tank"]["refunded_J"] + 1e-12
                  and st["blend_mean_over_slide"] < sw["blend_mean_over_slide"])
        claims.append(Claim(
            starved_st,
            "energy tanks: the non-passive action is scaled when the tank runs low",
            (f"paid {se['tank']['paid_J']:.3g} J of a {budget:.3g} J budget (+ refunds "
             f"{se['tank']['refunded_J']:.3g} J), tank never below "
             f"{se['tank']['min_J']:.3g} J (min {e.tank.min_level_J:g}); mean blend over the "
             f"slide {st['blend_mean_over_slide']:.2f} against {sw['blend_mean_over_slide']:.2f}"
             f" unlimited; contact lost {st['contact_loss_fraction']:.1%}"), ok))
    return claims


@register("variable-impedance", "Variable impedance on contact with an energy tank",
          "Sec. 4.5 (extension)", settings=SETTINGS, preflight=preflight, cases=case_configs)
def run_variable_impedance(cfg: AphiConfig, out_dir: Path, progress: Progress
                           ) -> ExperimentResult:
    progress("nine cases", 0.05)
    cases = case_configs(cfg)
    hover = [hover_push_case(cfg, *v) for v in HOVER_CASES.values()]
    runs = simulate_batch([*cases.values(), *(h for h, _ in hover)],
                          [*(ceiling_scenario(c) for c in cases.values()),
                           *(sc for _, sc in hover)])
    logs = dict(zip([*cases, *HOVER_CASES], runs, strict=True))
    metrics: dict[str, Any] = {}
    for name, log in logs.items():
        metrics[name] = (case_metrics(cases[name], log) if name in cases else
                         hover_case_metrics(log))
        log.to_parquet(out_dir / f"log_{name}.parquet")
    progress("figure", 0.9)
    figures = [_figure(cfg, logs, out_dir)]
    claims = [*_claims(cfg, metrics), _rotor_claim(metrics)]
    sw = metrics["switched"]
    summary = (f"switched N: contact lost {sw['contact_loss_fraction']:.1%} of the slide, "
               f"W_switch {sw['energy'].get('switching_work_J', 0.0):.3g} J")
    progress("done", 1.0)
    return ExperimentResult("variable-impedance", metrics=metrics, claims=claims,
                            figures=figures, logs=[f"log_{n}.parquet" for n in logs],
                            summary=summary)
