"""The ceiling slide's claims, figures and animation, from its metrics and logs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.experiments.ceiling.scans import (
    CORNER_BLEND_S,
)
from aphi.experiments.ceiling.scenario import (
    phases,
    tool_tip,
)
from aphi.experiments.metrics import percent_text as _pct
from aphi.experiments.registry import Claim, Progress
from aphi.sim.log import SimLog


def _figures(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path, tag: str = ""
             ) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = cfg.experiments.ceiling
    s = e.surface
    colors = {"small": "#d4a017", "big": "#7b2d8b"}
    ph = phases(cfg)
    r = cfg.vehicle.tool.tip_body_m
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for name, log in logs.items():
        n = float(getattr(e, f"N_{name}")[0, 0])
        lab = f"{name} (N_xx = {n:g})"
        axes[0, 0].plot(log.t, log["f_normal"], color=colors[name], lw=1.0, label=lab)
        axes[1, 0].plot(log.t, log["p"][:, 2], color=colors[name], lw=1.0, label=lab)
        axes[0, 1].plot(log.t, log["eta"][:, 0], color=colors[name], lw=1.0, label=lab)
        axes[1, 1].plot(log.t, log["eta"][:, 1], color=colors[name], lw=1.0, label=lab)
    log0 = next(iter(logs.values()))
    tip_x = log0["p_d"][:, 0] + r[0]
    for feature, c, w in (("dent", s.dent_center_m, s.dent_width_m),
                          ("bulge", s.bulge_center_m, s.bulge_width_m)):
        if w <= 0:
            continue
        ts = np.interp([c - w / 2, c + w / 2], tip_x[log0.t >= ph["slide_start"]],
                       log0.t[log0.t >= ph["slide_start"]])
        for ax in axes.ravel():
            ax.axvspan(ts[0], ts[1], color="0.92" if feature == "dent" else "#e8f0fb", zorder=0)
        axes[0, 0].text(ts.mean(), 0.0, feature, ha="center", va="bottom", fontsize=8)
    for ax, lab in zip(axes.ravel(), ("normal contact force (N)", "roll (rad)", "z_q (m, NED)",
                                      "pitch (rad)"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        for tt in (ph["slide_start"], ph["slide_end"]):
            ax.axvline(tt, color="k", ls="--", lw=0.7)
    axes[1, 0].invert_yaxis()
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].set_xlabel("time (s)")
    axes[1, 1].set_xlabel("time (s)")
    fig.suptitle("Sliding on an uneven ceiling: small vs big desired inertia N "
                 f"({cfg.physics} physics)")
    fig.tight_layout()
    f1 = f"ceiling{tag}.png"
    fig.savefig(out_dir / f1, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(12, 3.6))
    prof = s.profile()
    ax.fill_between(prof[:, 0], prof[:, 1], prof[:, 1].min() - 0.05, color="0.8",
                    label="ceiling")
    ax.plot(prof[:, 0], prof[:, 1], color="k", lw=1.0)
    for name, log in logs.items():
        tip = tool_tip(cfg, log)
        ax.plot(tip[:, 0], tip[:, 2], color=colors[name], lw=1.0, label=f"tool tip ({name})")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m, NED: up is negative)")
    ax.invert_yaxis()
    ax.set_ylim(prof[:, 1].max() + 0.06, prof[:, 1].min() - 0.04)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("Side view: tool-tip path against the ceiling profile")
    fig.tight_layout()
    f2 = f"ceiling_side_view{tag}.png"
    fig.savefig(out_dir / f2, dpi=110)
    plt.close(fig)
    return [f1, f2]


PRESS_DRIFT_BOUND_M = 0.01
"""A press that moves the tool tip less than this (horizontally, over the static press) is
called static."""


LATERAL_BOUND_M = 0.03
"""A slide whose tip stays within this distance across its direction keeps its line."""


ENGINE_LOSS_BOUND = 0.10
"""The two engines agree on a case when their contact-loss fractions differ by at most this."""


def _geometry_claim(label: str, paper: str, engines: dict[str, dict[str, Any]]) -> Claim:
    """The press is static and the slide keeps its line, for every case of every engine."""
    st = (f"[{label}] The press is static (tool tip within {100 * PRESS_DRIFT_BOUND_M:.0f} cm) "
          f"and the slide keeps its line (within {100 * LATERAL_BOUND_M:.0f} cm across)")
    parts, holds, tested = [], True, True
    for engine, cases in engines.items():
        for name in ("small", "big"):
            c = cases[name]
            d, y = c.get("press_tip_drift_m"), c.get("slide_lateral_excursion_m")
            if c.get("status", "ok") != "ok" or d is None or y is None:
                tested = False
                parts.append(f"{engine} {name}: not measured ({c.get('status', 'no slide')})")
                continue
            parts.append(f"{engine} {name}: press {100 * d:.2f} cm, across {100 * y:.2f} cm, "
                         f"yaw {c['slide_yaw_max_rad']:.3f} rad")
            holds &= d <= PRESS_DRIFT_BOUND_M and y <= LATERAL_BOUND_M
    measured = "; ".join(parts)
    if not holds:                       # a measured case already breaks a bound
        return Claim(st, paper, measured, False)
    if not tested:
        return Claim(st, paper, "not tested: a case diverged or did not slide; " + measured,
                     None)
    return Claim(st, paper, measured, True)


def _engines_claim(label: str, b: dict[str, Any], m: dict[str, Any],
                   spread: dict[str, Any] | None = None) -> Claim:
    """The engines' contact loss per case within :data:`ENGINE_LOSS_BOUND`; with ``spread``
    (:func:`seed_spread`) the built-in range over seeds and each engine's press drift are
    reported beside it."""
    st = (f"[{label}] The built-in contact model and MuJoCo agree on the contact loss of each "
          f"case (within {100 * ENGINE_LOSS_BOUND:.0f} points)")
    paper = "consistency check of the simulation (not a claim of the paper)"
    parts, holds = [], True
    for name in ("small", "big"):
        lb, lm = b[name].get("contact_loss_fraction"), m[name].get("contact_loss_fraction")
        if lb is None or lm is None:
            why = b[name].get("status") if lb is None else m[name].get("status")
            return Claim(st, paper, f"not tested: the {name}-N case has no contact loss in one "
                         f"engine ({why})", None)
        text = f"{name}: built-in {_pct(lb)}, MuJoCo {_pct(lm)}"
        sp = (spread or {}).get(name)
        if sp and sp["contact_loss_min"] is not None and len(sp["seeds"]) > 1:
            text += (f" (built-in over {len(sp['seeds'])} seeds {_pct(sp['contact_loss_min'])}"
                     f" to {_pct(sp['contact_loss_max'])})")
        if spread is not None:
            db, dm = b[name].get("press_tip_drift_m"), m[name].get("press_tip_drift_m")
            if db is not None and dm is not None:
                text += f", press drift {100 * db:.0f} vs {100 * dm:.0f} cm"
        parts.append(text)
        holds &= abs(lb - lm) <= ENGINE_LOSS_BOUND
    return Claim(st, paper, "; ".join(parts), bool(holds))


MIN_CONTACT_LOSS = 0.005
"""A contact comparison is judged only when the small-N case lost contact more than this
fraction of the slide (otherwise neither case shows the effect)."""


def _num(v: float | None, f: str = ".2f") -> str:
    return "not measured" if v is None else format(v, f)


def _contact_claim(statement: str, paper: str, s: dict[str, Any], b: dict[str, Any],
                   where: str) -> Claim:
    measured = (f"contact lost {_pct(s['contact_loss_fraction'])} of the slide "
                f"({s['n_contact_losses']} lift-offs) with small N vs "
                f"{_pct(b['contact_loss_fraction'])} ({b['n_contact_losses']}) with big N; "
                f"normal force std {_num(s['normal_force_std_N'])} vs "
                f"{_num(b['normal_force_std_N'])} N ({where})")
    for name, c in (("small", s), ("big", b)):
        if c.get("status", "ok") != "ok":
            return Claim(statement, paper, f"not tested: the {name}-N case diverged at "
                         f"{c.get('stopped_at_s', 0.0):.2f} s ({c['status']}); {measured}", None)
    if s["contact_loss_fraction"] is None or b["contact_loss_fraction"] is None:
        why = (s.get("not_measured") or b.get("not_measured") or {}).get(
            "contact_loss_fraction", "")
        return Claim(statement, paper, f"not tested: {why}; {measured}", None)
    if s["contact_loss_fraction"] <= MIN_CONTACT_LOSS:
        return Claim(statement, paper,
                     f"not tested: the small-N case lost contact only "
                     f"{_pct(s['contact_loss_fraction'])} of the slide (at most "
                     f"{_pct(MIN_CONTACT_LOSS)}), so neither case shows the loss a bigger N "
                     f"should prevent; {measured}", None)
    holds = bool(s["slide_completed"] and b["slide_completed"]
                 and b["contact_loss_fraction"] <= s["contact_loss_fraction"]
                 and b["normal_force_std_N"] < s["normal_force_std_N"])
    stuck = [n for n, c in (("small", s), ("big", b)) if not c["slide_completed"]]
    if stuck:
        measured += (f"; the {' and '.join(stuck)}-N slide did not cross the ceiling's "
                     "features (not completed)")
    return Claim(statement, paper, measured, holds)


CORNER_BOUND = 3.0
"""The compensated command's largest jump at a reference corner, as a multiple of its
neighbours', below which there is no one-step spike."""


def _corner_claim(method: str, cases: dict[str, Any], blended: dict[str, Any]) -> Claim:
    """No one-step spike of the compensated command at the reference's corners: judged on
    the reference with blended corners (:data:`CORNER_BLEND_S`); with the paper's reference
    the law's own jump (``omega_des``) is shown beside the command's."""
    st = (f"[rotors, compensation {method}] No one-step spike of the compensated command at "
          f"the reference's corners (largest jump within {CORNER_BOUND:g}x its neighbours', "
          f"corners blended over {CORNER_BLEND_S:g} s)")
    paper = "actuator compensation (not in the paper)"
    bad = [f"{n} N {c['status']} at {c['stopped_at_s']:.2f} s" for n, c in blended.items()
           if c.get("status") != "ok"]
    if bad:
        return Claim(st, paper, "not tested: " + "; ".join(bad), None)
    vals = {n: c.get("corner_jump_ratio") for n, c in blended.items()}
    if any(v is None for v in vals.values()):
        missing = [n for n, v in vals.items() if v is None]
        return Claim(st, paper, "not tested: no corner inside the run of "
                     + ", ".join(missing), None)
    paper_ref = "; ".join(
        f"{n} N command {_num(c.get('corner_jump_ratio'))}x, law "
        f"{_num(c.get('corner_law_jump_ratio'))}x" if c.get("status") == "ok"
        else f"{n} N diverged" for n, c in cases.items())
    return Claim(st, paper, "; ".join(f"{n} N: {v:.2f}x" for n, v in vals.items())
                 + f" (the paper's piecewise-linear reference: {paper_ref}, the law steps "
                 "with the reference's velocity)", max(vals.values()) <= CORNER_BOUND)


def _compensation_claim(method: str, cases: dict[str, Any]) -> Claim:
    """The contact claim on the motors with one compensation. A case that diverged is not a
    contact finding (the controller failed, whatever the contact did): the comparison is
    then "not tested", with where and how it diverged."""
    st = (f"[rotors, compensation {method}] A bigger N keeps contact better and the force "
          "steadier")
    paper = "Sec. 4.5, Fig. 8 (on the motors, with this compensation)"
    s, b = cases["small"], cases["big"]
    for name, c, other in (("big", b, s), ("small", s, b)):
        if c.get("status") != "ok":
            return Claim(st, paper, f"not tested: the {name}-N case diverged at "
                         f"{c['stopped_at_s']:.2f} s (first touch {c.get('first_touch_s')} s): "
                         f"{c['status']}; the other lost contact "
                         f"{_pct(other.get('contact_loss_fraction'))} of the slide", None)
    return _contact_claim(st, paper, s, b, f"built-in physics, {method}")


def _animation(cfg: AphiConfig, logs: dict[str, SimLog], out_dir: Path,
               progress: Progress) -> str:
    """The animated side view of both cases against the ceiling (``ceiling.gif``)."""
    from aphi.report.animation import side_view_animation

    name = f"ceiling{'' if cfg.physics == 'builtin' else '_' + cfg.physics}.gif"
    side_view_animation(logs, out_dir / name, cfg.vehicle.rotors.arm_m,
                        cfg.vehicle.tool.tip_body_m,
                        ceiling=cfg.experiments.ceiling.surface.profile(), frame_s=0.2,
                        title=f"ceiling: side view (small and big N, {cfg.physics} physics)",
                        progress=lambda f: progress("animation", 0.1 + 0.1 * f))
    return name
