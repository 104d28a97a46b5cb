"""Hover-push's claims, figures and animation, from its metrics and logs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.experiments.hover_push.cases import (
    MIN_PITCH_EXCITATION_RAD,
    MIN_PUSH_SAMPLES,
    NO_PUSH,
    PITCH,
    push_window,
)
from aphi.experiments.hover_push.scans import (
    _holds_n,
    _n_errors,
)
from aphi.experiments.metrics import (
    energy_residual,
    percent_text,
)
from aphi.experiments.registry import Claim, Progress
from aphi.sim.log import SimLog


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
