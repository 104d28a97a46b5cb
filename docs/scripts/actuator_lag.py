"""Figure and numbers of docs/actuator_compensation.md: the identified pitch inertia against the
motor time constant, predicted by the 1-DOF model and simulated, for each compensation.

    python docs/scripts/actuator_lag.py [--realistic RUN/metrics.json] [--out docs/figures]

(1) the 1-DOF model of :mod:`aphi.control.lag_analysis` under the hover-push half-sine as a
pure pitch torque, identified like a flight log; (2) the whole vehicle in the same conditions
(rotor model, true state, no horizontal position loop, the same pure torque); (3) optionally
the realistic stack's lag scan of ``aphi run hover-push --stack realistic`` (UKF state, the
push at the tool tip, position loop), read from its metrics.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from aphi import load_config
from aphi.control.lag_analysis import PitchModel, identify, simulate_pitch
from aphi.experiments import hover_push
from aphi.experiments.metrics import identify_axis
from aphi.sim.simulator import simulate_batch

TAUS = (0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06)
METHODS = ("none", "inverse_model", "rotor_speed_feedback")
J, D, K, TORQUE = 0.0172, 0.15, 2.0, -0.4242


def one_dof(N: float, T: float, method: str) -> float | None:
    t = np.arange(0.0, 10.0, 1e-3)

    def te(x: float) -> float:
        return TORQUE * np.sin(np.pi * (x - 1.0) / 0.3) if 1.0 <= x < 1.3 else 0.0

    def ted(x: float) -> float:
        return TORQUE * np.pi / 0.3 * np.cos(np.pi * (x - 1.0) / 0.3) if 1.0 <= x < 1.3 else 0.0

    # the 1-DOF feedback is on measured speeds; on its own model it is the inverse model
    y = simulate_pitch(PitchModel(J, N, D, K, T, method), t, te, ted)
    if not np.all(np.isfinite(y)) or np.abs(y[:, 0]).max() > 1.5:
        return None
    k = t >= 0.8
    return identify(t[k], y[k, 0], y[k, 1], np.array([te(x) for x in t[k]]))[0]


def full_simulation() -> dict[str, dict[str, list[float | None]]]:
    push = ("experiments.hover_push.push=[{profile='half_sine', start_s=1.0, duration_s=0.3, "
            f"torque_body_Nm=[0.0, {TORQUE}, 0.0], point='com'}}]")
    cfgs, keys = [], []
    for m in METHODS:
        for T in TAUS:
            base = load_config("paper", [
                "vehicle.rotors.enabled=true", f"vehicle.rotors.tau_motor_s={T}",
                f"actuator_compensation.method={m}", push, "tracker.K_p_pos=[0, 0, 9]",
                "tracker.K_d_pos=[0, 0, 6]"])
            for name, c in hover_push.case_configs(base).items():
                cfgs.append(c)
                keys.append((m, name))
    logs = simulate_batch(cfgs, [hover_push.scenario(c) for c in cfgs], raise_on_failure=False)
    out: dict[str, dict[str, list[float | None]]] = {}
    for (m, name), _c, log in zip(keys, cfgs, logs, strict=True):
        n = identify_axis(log, 1, 0.8, float(log.t[-1])).N if log.status == "ok" else None
        out.setdefault(m, {}).setdefault(name, []).append(n)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--realistic", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).parents[1] / "figures")
    args = ap.parse_args()
    Ns = {"small": 0.008, "big": 0.03}
    pred = {m: {c: [one_dof(n, T, m) for T in TAUS] for c, n in Ns.items()}
            for m in ("none", "inverse_model")}
    sim = full_simulation()
    real = None
    if args.realistic is not None:
        scan = json.loads(args.realistic.read_text())["metrics"]["motor_lag_scan"]
        real = {m: {c: [next((Ns[c] * (1 - r[f"{c}_identified_N_relative_error"])
                              if r[f"{c}_identified_N_relative_error"] is not None else None)
                             for r in scan if r["method"] == m and r["tau_motor_s"] == T)
                        for T in TAUS] for c in Ns} for m in METHODS}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    colors = {"none": "tab:red", "inverse_model": "tab:blue", "rotor_speed_feedback": "tab:green"}
    ms = np.array(TAUS) * 1e3
    for ax, (case, n) in zip(axes, Ns.items(), strict=True):
        ax.axhline(n, color="k", lw=0.8, label="commanded N")
        for m in ("none", "inverse_model"):
            p = [np.nan if v is None else v for v in pred[m][case]]
            ax.plot(ms, p, "--", color=colors[m], label=f"1-DOF prediction, {m}")
        for m in METHODS:
            s = [np.nan if v is None else v for v in sim[m][case]]
            ax.plot(ms, s, "o", color=colors[m], label=f"simulated (pure torque), {m}")
            if real is not None:
                r = [np.nan if v is None else v for v in real[m][case]]
                ax.plot(ms, r, "x", color=colors[m], ms=7,
                        label=f"realistic stack (tip push, UKF), {m}")
        ax.set_xlabel("motor time constant tau (ms)")
        ax.set_ylabel("identified N_yy (kg m^2)")
        ax.set_title(f"{case} N = {n:g}; missing points: diverged", fontsize=10)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=6.5, loc="lower left")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "actuator_lag_identified_N.png", dpi=110)
    print(json.dumps({"tau_s": TAUS, "one_dof": pred, "simulated_pure_torque": sim,
                      "realistic": real}, indent=1))


if __name__ == "__main__":
    main()
