"""Regenerate the tables of numbers in the docs from an ``aphi reproduce`` output.

    python docs/scripts/tables.py RUNS_DIR [--check] [--docs DIR] [--only NAME ...]

Each generated table sits in a docs page between ``<!-- generated: NAME -->`` and
``<!-- end generated -->``; this script rewrites the block from ``RUNS_DIR/<experiment>/
metrics.json`` (``aphi reproduce --out RUNS_DIR``). ``--check`` only reports the blocks that
would change (exit 1 if any). No number in these blocks is typed by hand. Every page is
rendered before any is written: a table that cannot be generated (a missing experiment, a
malformed metrics file) changes no page (exit 2); a metric that was not measured (null)
renders as a dash.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from aphi.experiments.controllers import controller_label
from aphi.report.html import claim_status

DOCS = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end generated -->)",
                   re.S)


def _f(v: Any, fmt: str = ".4g") -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, fmt)
    return str(v)


def _scaled(v: Any, factor: float) -> Any:
    """``v * factor``, or None for a metric that was not measured."""
    return None if v is None else v * factor


def _pct(v: Any) -> str:
    return "—" if v is None else f"{100 * v:.1f} %"


def _load(runs: Path, name: str) -> dict[str, Any]:
    return json.loads((runs / name / "metrics.json").read_text())["metrics"]


def hover_push_cases(runs: Path) -> str:
    m = _load(runs, "hover-push")
    rows = [("pitch settling time (s, 2 % band)", "settling_time_s", ".3f"),
            ("attitude-error settling time (s)", "attitude_error_settling_time_s", ".3f"),
            ("peak pitch (rad)", "peak_pitch_rad", ".3f"),
            ("max position error (m)", "max_position_error_m", ".3f"),
            ("identified N (pitch)", "identified_N", ".5f"),
            ("identified N, relative error", "identified_N_relative_error", ".2%"),
            ("identified N (roll)", "identified_N_roll", ".5f"),
            ("identified N (roll), relative error", "identified_N_roll_relative_error", ".2%"),
            ("energy-balance residual (relative)", "energy_balance_residual", ".2e")]
    out = ["| metric | small N | big N |", "| --- | --- | --- |"]
    for label, key, fmt in rows:
        out.append(f"| {label} | {_f(m['small'].get(key), fmt)} | {_f(m['big'].get(key), fmt)} |")
    return "\n".join(out)


def ceiling_cases(runs: Path) -> str:
    m = _load(runs, "ceiling")
    mj = m.get("mujoco", {})
    cols = [("built-in small", m["small"]), ("built-in big", m["big"])]
    cols += [(f"MuJoCo {n}", mj[n]) for n in ("small", "big") if n in mj]
    rows = [("slide completed", "slide_completed", ""), ("contact lost", "contact_loss_fraction",
                                                          "pct"),
            ("lift-offs (>= 5 ms)", "n_contact_losses", ""),
            ("normal force mean (N)", "normal_force_mean_N", ".3f"),
            ("normal force std (N)", "normal_force_std_N", ".3f"),
            ("F/T normal force std (N)", "ft_normal_force_std_N", ".3f"),
            ("z std (m)", "z_std_m", ".4f"), ("roll std (rad)", "roll_std_rad", ".4f"),
            ("pitch std (rad)", "pitch_std_rad", ".4f")]
    out = ["| metric (slide) | " + " | ".join(c for c, _ in cols) + " |",
           "| --- |" + " --- |" * len(cols)]
    for label, key, fmt in rows:
        vals = [_pct(c.get(key)) if fmt == "pct" else _f(c.get(key), fmt) for _, c in cols]
        out.append(f"| {label} | " + " | ".join(vals) + " |")
    return "\n".join(out)


def _feedforward_rows(m: dict[str, Any], stack: str) -> list[str]:
    ff = m.get("feedforward") or {}
    variants: list[tuple[str, dict[str, Any]]] = [("paper's tracker, built-in",
                                                   {"small": m["small"], "big": m["big"]})]
    if m.get("mujoco"):
        variants.append(("paper's tracker, MuJoCo", m["mujoco"]))
    if ff.get("builtin"):
        variants.append(("feed-forward, built-in", ff["builtin"]))
    if ff.get("mujoco"):
        variants.append(("feed-forward, MuJoCo", ff["mujoco"]))
    for r in ff.get("lowpass", []):
        variants.append((f"feed-forward low-passed {r['time_constant_s']:g} s, built-in", r))

    def cell(c: dict[str, Any], key: str, fmt: str) -> str:
        if c.get("status", "ok") != "ok":
            return "diverged"
        v = c.get(key)
        if fmt == "pct":
            return _pct(v)
        return _f(_scaled(v, 100.0), ".1f") if fmt == "cm" else _f(v, fmt)

    out = []
    for label, cases in variants:
        cells = [cell(cases[n], k, f) for k, f in (("contact_loss_fraction", "pct"),
                                                   ("press_tip_drift_m", "cm"),
                                                   ("slide_lateral_excursion_m", "cm"),
                                                   ("normal_force_std_N", ".2f"))
                 for n in ("small", "big")]
        out.append(f"| {stack} | {label} | " + " | ".join(cells) + " |")
    return out


def ceiling_feedforward(runs: Path) -> str:
    out = ["| stack | tracker, engine | contact lost small | big | press drift small (cm) | big "
           "| across the slide small (cm) | big | force std small (N) | big |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    out += _feedforward_rows(_load(runs, "ceiling"), "ideal")
    if (runs / "ceiling-realistic" / "metrics.json").exists():
        out += _feedforward_rows(_load(runs, "ceiling-realistic"), "realistic")
    return "\n".join(out)


def ceiling_seed_spread(runs: Path) -> str:
    """The paper's tracker in both engines, with the built-in physics' range over seeds (the
    noise realization): contact loss and the press drift, per stack and case."""
    out = ["| stack | case | contact lost: built-in | built-in over seeds | MuJoCo | press drift "
           "(cm): built-in | built-in over seeds | MuJoCo |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for stack, name in (("ideal", "ceiling"), ("realistic", "ceiling-realistic")):
        if not (runs / name / "metrics.json").exists():
            continue
        m = _load(runs, name)
        sp, mj = m.get("seed_spread") or {}, m.get("mujoco") or {}
        for case in ("small", "big"):
            s = sp.get(case) or {}

            def span(key: str, scale: float, fmt: str, unit: str,
                     s: dict[str, Any] = s) -> str:
                got = [v for v in s.get(key) or [] if v is not None]
                if not got:
                    return "—"
                lo, hi = min(got) * scale, max(got) * scale
                return f"{lo:{fmt}}-{hi:{fmt}}{unit} ({len(got)} seeds)"

            c, j = m[case], mj.get(case, {})
            out.append(f"| {stack} | {case} | {_pct(c.get('contact_loss_fraction'))} | "
                       f"{span('contact_loss_fraction', 100.0, '.1f', ' %')} | "
                       f"{_pct(j.get('contact_loss_fraction'))} | "
                       f"{_f(_scaled(c.get('press_tip_drift_m'), 100.0), '.0f')} | "
                       f"{span('press_tip_drift_m', 100.0, '.0f', '')} | "
                       f"{_f(_scaled(j.get('press_tip_drift_m'), 100.0), '.0f')} |")
    return "\n".join(out)


def ceiling_cross_check(runs: Path) -> str:
    rows = _load(runs, "ceiling").get("cross_check") or []
    out = ["| check | quantity | built-in | MuJoCo | difference | target | status |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        out.append(f"| {r['check']} | {r['quantity']} | {_f(r['builtin'])} | {_f(r['mujoco'])} "
                   f"| {_f(r['difference'], '.3g')} | {r['target']} | {r['status']} |")
    return "\n".join(out)


def variable_impedance_cases(runs: Path) -> str:
    m = _load(runs, "variable-impedance")
    out = ["| case | contact lost | force std (N) | W_switch (J) | residual | with W_switch "
           "booked | extended (H_d + T) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, c in m.items():
        if not isinstance(c, dict) or "energy" not in c or "contact_loss_fraction" not in c:
            continue
        e = c["energy"]
        out.append(f"| {name} | {_pct(c['contact_loss_fraction'])} | "
                   f"{_f(c['normal_force_std_N'], '.3f')} | {_f(e.get('switching_work_J'), '.3g')}"
                   f" | {_f(e.get('residual_relative'), '.2e')} | "
                   f"{_f(e.get('residual_with_switching_relative'), '.2e')} | "
                   f"{_f(e.get('extended_residual_relative'), '.2e')} |")
    return "\n".join(out)


def faults_table(runs: Path) -> str:
    m = _load(runs, "faults")
    out = ["| task | fault | survived | peak attitude dev. (rad) | peak position dev. (m) | "
           "recovered after (s) | on observer (s) | contact lost in fault | non-finite inputs |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for task in ("hover-push", "ceiling"):
        for name, r in m[task].items():
            surv = "yes" if r["survived"] else ("infeasible" if "infeasible" in r else "no")
            out.append(f"| {task} | {name} | {surv} | {_f(r['peak_attitude_deviation_rad'], '.3f')}"
                       f" | {_f(r['peak_position_deviation_m'], '.3f')} | "
                       f"{_f(r['time_to_recover_s'], '.2f')} | {_f(r['time_on_observer_s'], '.2f')}"
                       f" | {_pct(r.get('contact_loss_fraction_during_fault'))} | "
                       f"{r['nonfinite_inputs_applied']} |")
    return "\n".join(out)


def variable_impedance_actuator_port(runs: Path) -> str:
    m = _load(runs, "variable-impedance")
    out = ["| case | actuator port (J) | W_switch (J) | tank paid / refunded for it (J) | "
           "unpaid (J) | Prop. 2 residual | extended (H_d + T) | with the unpaid booked |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in ("switched_tank_rotors", "hover_push_switched_tank_rotors",
                 "hover_push_switched_tank_rotors_uncompensated",
                 "hover_push_starved_tank_rotors_uncompensated"):
        e = m[name]["energy"]
        t = e.get("tank", {})
        out.append(f"| {name} | {_f(e.get('actuator_port_J'), '.3g')} | "
                   f"{_f(e.get('switching_work_J'), '.3g')} | "
                   f"{_f(t.get('actuator_paid_J'), '.3g')} / "
                   f"{_f(t.get('actuator_refunded_J'), '.3g')} | "
                   f"{_f(t.get('actuator_unpaid_J'), '.3g')} | "
                   f"{_f(e.get('residual_relative'), '.2e')} | "
                   f"{_f(e.get('extended_residual_relative'), '.2e')} | "
                   f"{_f(e.get('extended_residual_with_unpaid_relative'), '.2e')} |")
    return "\n".join(out)


def faults_effectiveness(runs: Path) -> str:
    m = _load(runs, "faults")["effectiveness_estimate"]
    out = ["| task | run | judged from - to (s) | healthy rotors' largest error | faulted rotor "
           "settled after (s) | its error at the end |", "| --- | --- | --- | --- | --- | --- |"]
    for task, rows in m.items():
        for name, r in rows.items():
            t0, t1 = r["estimate_window_s"]
            out.append(f"| {task} | {name} | {_f(t0, '.2f')} - {_f(t1, '.2f')} | "
                       f"{_pct(r['healthy_estimate_error_max'])} | "
                       f"{_f(r.get('faulted_estimate_settle_s'), '.2f')} | "
                       f"{_pct(r.get('faulted_estimate_error_final'))} |")
    return "\n".join(out)


def estimation_sources(runs: Path) -> str:
    m = _load(runs, "estimation")["biased"]
    names = {"ft_raw": "raw sensor", "ft_filtered": "low-pass filtered",
             "ft_unbiased": "filtered, bias removed", "observer": "Lyapunov observer",
             "momentum_observer": "momentum observer"}
    axes = ("f_x", "f_y", "f_z", "tau_x", "tau_y", "tau_z")
    out = ["| source | " + " | ".join(f"{a} rmse" for a in axes) + " | lag f_x (ms) | "
           "hover noise f_x | f_z offset |", "| --- |" + " --- |" * 9]
    for key, label in names.items():
        r = m[key]
        out.append(f"| {label} | " + " | ".join(_f(r[a]["rmse"], ".3f") for a in axes)
                   + f" | {_f(_scaled(r['f_x']['lag_s'], 1e3), '.0f')} | "
                   f"{_f(r['f_x']['noise_std'], '.3f')} | {_f(r['f_z']['offset'], '.3f')} |")
    return "\n".join(out)


def estimation_closed_loop(runs: Path) -> str:
    m = _load(runs, "estimation")["closed_loop"]
    out = ["| source | identified N_yy | error | pitch settling (s) | wrench error rms force (N) "
           "| torque (N m) |", "| --- | --- | --- | --- | --- | --- |"]
    for key, r in m.items():
        out.append(f"| {key} | {_f(r['identified_N'], '.5f')} | "
                   f"{_f(r['identified_N_relative_error'], '.1%')} | "
                   f"{_f(r['settling_time_s'], '.2f')} | "
                   f"{_f(r['wrench_error_rms_force_N'], '.3g')} | "
                   f"{_f(r['wrench_error_rms_torque_Nm'], '.3g')} |")
    return "\n".join(out)


def stack_comparison(runs: Path) -> str:
    data = json.loads((runs / "stack_comparison.json").read_text())
    extra = [k for k in ("realistic, inverse_model", "realistic, rotor_speed_feedback")]
    head = ["ideal", "realistic", *extra]
    out = ["| experiment | metric | " + " | ".join(f"{h} ({c})" for h in head
                                                 for c in ("small", "big")) + " |",
           "| --- | --- |" + " --- |" * (2 * len(head))]
    for exp, rows in data.items():
        by_metric: dict[str, dict[str, dict[str, Any]]] = {}
        for r in rows:
            case, metric = r["case"], r["metric"]
            if case not in ("small", "big"):
                # rows per controller (experiment controllers): the case is the metric's prefix
                size, _, rest = metric.partition("_")
                case, metric = size, f"{rest} ({_law_name(r['case'])})"
            by_metric.setdefault(metric, {})[case] = r
        for metric, cases in by_metric.items():
            cells = []
            for h in head:
                for c in ("small", "big"):
                    v = cases.get(c, {}).get(h)
                    cells.append(_f(v, ".4g") if not isinstance(v, str)
                                 else v.split(":")[0])        # "diverged: <why>" -> "diverged"
            out.append(f"| {exp} | {metric} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def hover_push_damping_scan(runs: Path) -> str:
    rows = _load(runs, "hover-push").get("damping_scan") or []
    out = ["| K_bar_R (pitch) | zeta small | zeta big | settle small (s) | settle big (s) | "
           "bigger N slower? |", "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        big = r["big_settling_time_s"]
        out.append(f"| {_f(r['K_bar_R_pitch'], '.4g')} | {_f(r['small_damping_ratio'], '.2f')} "
                   f"| {_f(r['big_damping_ratio'], '.2f')} | "
                   f"{_f(r['small_settling_time_s'], '.2f')} | "
                   f"{'not settled' if big is None else _f(big, '.2f')} | "
                   f"{_f(r['claim_holds'])} |")
    return "\n".join(out)


def ceiling_condition_scan(runs: Path) -> str:
    rows = _load(runs, "ceiling").get("condition_scan") or []
    out = ["| varied | value | small: lost / lift-offs | big: lost / lift-offs | big completed "
           "| finding holds |", "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        out.append(f"| {r['varied']} | {_f(r['value'])} | "
                   f"{_pct(r['small_contact_loss_fraction'])} / {r['small_n_contact_losses']} | "
                   f"{_pct(r['big_contact_loss_fraction'])} / {r['big_n_contact_losses']} | "
                   f"{_f(r['big_slide_completed'])} | {_f(r['big_keeps_contact_better'])} |")
    return "\n".join(out)


def robustness_studies(runs: Path) -> str:
    m = _load(runs, "robustness")

    def series(key: str, fmt: str = ".3g") -> str:
        return ", ".join(f"{k}: {_f(v, fmt)}" for k, v in m[key].items())

    d = m["d_torque_noise_by_N_yy"]
    out = ["| study | simulated (parameter: value) |", "| --- | --- |",
           f"| (a) rms w_di force (N) by k_bar_T | {series('a_rms_di_force_N_by_k_bar_T')} |",
           f"| (b) rms w_co force (N) by m_d | {series('b_rms_co_force_N_by_m_d')} |",
           f"| (c) max w_es torque (N m) by attitude noise | "
           f"{series('c_max_es_torque_Nm_by_noise')} |",
           "| (d) rms target residual (N m) by N_yy: simulated / closed-loop prediction / "
           "printed (55) | " + ", ".join(
               f"{k}: {_f(v['rms_torque_residual_Nm'], '.3g')} / "
               f"{_f(v['rms_torque_noise_closed_loop_Nm'], '.3g')} / "
               f"{_f(v['rms_torque_noise_printed_Nm'], '.3g')}" for k, v in d.items()) + " |"]
    return "\n".join(out)


RESULTS = DOCS.parent / "benchmarks"
"""Benchmark outputs the performance tables are generated from (committed with the code)."""


def _bench(name: str) -> dict[str, Any]:
    return json.loads((RESULTS / name).read_text())


def _rate(v: float | None) -> str:
    if v is None:
        return "—"
    return f"{v / 1e6:.2f} M" if v >= 1e6 else f"{v / 1e3:.0f} k" if v >= 1e3 else f"{v:.0f}"


def _machine(d: dict[str, Any]) -> str:
    m = d["machine"]
    return f"{m['cpu']}, {m['cores']} cores, {m['arch']}, Python {m['python']}"


def performance_peers(runs: Path) -> str:
    """``benchmarks/results/peers.json`` (``bench_peers.py --json``)."""
    d = _bench("results/peers.json")
    rows, nb, big = d["rows"], d["batch"], d["big"]
    v = d["versions"]

    def get(name: str) -> float | None:
        r = rows.get(name)
        return None if r is None or "error" in r else r["steps_per_s"]

    sizes = [1, nb] + ([big] if big else [])
    head = "| workload | " + " | ".join(f"{n:,} vehicle{'s' if n > 1 else ''}"
                                         for n in sizes) + " |"
    out = [f"Measured {d['date']} on {_machine(d)}; aphi {v['aphi']} (numba {v['numba']}), "
           f"crazyflow {v['crazyflow']} (JAX {v['jax']}), RotorPy {v['rotorpy']}; "
           f"{d['seconds']:g} simulated seconds per run; vehicle-steps/s.", "",
           head, "| --- |" + " --- |" * len(sizes)]
    names = [("crazyflow RK4, 2 kHz physics / 1 kHz control (like for like)",
              "crazyflow RK4 2 kHz / 1 kHz, {n} vehicle"),
             ("crazyflow Euler, 500 Hz (its default)", "crazyflow Euler 500 Hz (default), {n} "
              "vehicle"),
             ("RotorPy (SE(3) control, 500 Hz)", "RotorPy SE3 500 Hz, {n} vehicle"),
             ("**aphi hover**", "aphi hover RK4 2 kHz / 1 kHz, {n} vehicle"),
             ("aphi full interaction loop (contact, F/T sensor, both observers, noise)",
              "aphi interaction loop, {n} vehicle"),
             ("aphi realistic stack (rotors, IMU, motion capture, UKF)",
              "aphi realistic stack, {n} vehicle")]
    for label, key in names:
        cells = []
        for n in sizes:
            k = key.format(n=n) + ("" if n == 1 else "s")
            cells.append(_rate(get(k)))
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    ratios = d["like_for_like"]
    out += ["", "aphi hover / crazyflow RK4, like for like: " + ", ".join(
        f"{k}: {ratios[k]:.2f}x" for k in ratios) + "."]
    return "\n".join(out)


def performance_guard(runs: Path) -> str:
    """``benchmarks/speed_guard.json`` (``speed_guard.py --record``)."""
    d = _bench("speed_guard.json")
    out = [f"Recorded {d['date']} on {_machine(d)}; "
           f"{d['vehicles']} vehicles, {d['threads']} thread.", "",
           "| workload | aphi vehicle-steps/s | reference vehicle-steps/s | ratio | CI fails "
           "below |", "| --- | --- | --- | --- | --- |"]
    for name, r in d["ratios"].items():
        m = d["measured"][name]
        out.append(f"| {name} | {_rate(m['aphi_steps_per_s'])} | "
                   f"{_rate(m['reference_steps_per_s'])} | {r:.4f} | {0.6 * r:.4f} |")
    return "\n".join(out)


def performance_reproduce(runs: Path) -> str:
    """``benchmarks/results/reproduce.json`` (``bench_reproduce.py --json``)."""
    d = _bench("results/reproduce.json")
    c, w = d["cold"], d["warm"]

    def mmss(s: float) -> str:
        return f"{int(s // 60)} min {s - 60 * (s // 60):.0f} s"

    return "\n".join([
        f"Measured {d['date']} at commit {d['commit']} on {_machine(d)}.", "",
        "| `aphi reproduce` on a clean clone | wall time | peak memory (largest process) |",
        "| --- | --- | --- |",
        f"| cold (kernels compiled first) | {mmss(c['wall_s'])} | {c['max_rss_mb']:.0f} MB |",
        f"| warm (kernels from the cache) | {mmss(w['wall_s'])} | {w['max_rss_mb']:.0f} MB |",
        f"| difference (compiling and caching the kernels) | "
        f"{mmss(c['wall_s'] - w['wall_s'])} | |"])


def lag_closed_form(runs: Path) -> str:
    """The 1-DOF pitch loop without compensation (``aphi.control.lag_analysis``, closed
    form): apparent damping and inertia at low frequency."""
    from aphi.control.lag_analysis import PitchModel, apparent_inertia_damping

    J, D, K = 0.0172, 0.15, 2.0
    out = ["| `N` | `T` | apparent damping (low frequency) | apparent inertia (low frequency) |",
           "| --- | --- | --- | --- |"]
    for N, T in ((0.008, 0.02), (0.008, 0.03), (0.03, 0.02), (0.03, 0.03), (0.03, 0.05)):
        n_app, d_app = apparent_inertia_damping(PitchModel(J, N, D, K, T))
        out.append(f"| {N:g} | {1e3 * T:g} ms | {d_app:.3f} ({100 * d_app / D:.0f} % of D) | "
                   f"{100 * (n_app - N) / N:+.0f} % |")
    return "\n".join(out)


def lag_modes(runs: Path) -> str:
    """Modes of the 1-DOF compensated loop (``state_matrix``): the derivative along the
    target against along the predicted motion."""
    import numpy as np

    from aphi.control.lag_analysis import PitchModel, state_matrix

    J, D, K = 0.0172, 0.15, 2.0
    out = ["| `N` | `T` | torque-error mode along the target (1/s) | closed form `D/N - 1/T` | "
           "largest real part along the predicted motion (1/s) |",
           "| --- | --- | --- | --- | --- |"]
    for N, T in ((0.004, 0.03), (0.004, 0.06), (0.008, 0.06), (0.03, 0.03), (0.03, 0.06)):
        m = PitchModel(J, N, D, K, T, "inverse_model")
        old = np.linalg.eigvals(state_matrix(m, "target"))
        new = np.linalg.eigvals(state_matrix(m, "predicted"))
        mode = old[np.argmin(np.abs(old - (D / N - 1 / T)))].real
        out.append(f"| {N:g} | {1e3 * T:g} ms | {mode:+.2f} | {D / N - 1 / T:+.2f} | "
                   f"{new.real.max():+.2f} |")
    return "\n".join(out)


def loop_modes(runs: Path) -> str:
    """``docs/data/loop_modes.json`` (``docs/scripts/loop_modes.py``)."""
    d = json.loads((DOCS / "data" / "loop_modes.json").read_text())
    rows = d["rows"]
    Ts = sorted({r["T"] for r in rows if r["T"] is not None})
    out = [f"Computed {d['date']}; spectral radius of the loop over one control period "
           "(below 1: stable), and in brackets the least stable mode's rate (1/s).", "",
           "| method | `N` | " + " | ".join(f"`T` = {1e3 * T:g} ms" for T in Ts) + " |",
           "| --- | --- |" + " --- |" * len(Ts)]

    def cell(r: dict[str, Any] | None) -> str:
        if r is None:
            return "—"
        if r["radius"] is None:
            return "diverged"
        mark = "" if r["radius"] < 1.0 else " **unstable**"
        return f"{r['radius']:.5f} ({r['rate'][0]:+.2f}){mark}"

    for method in ("ideal stack", "none", "inverse_model", "rotor_speed_feedback"):
        for N in sorted({r["N"] for r in rows}):
            if method == "ideal stack":
                r = next((x for x in rows if x["method"] == method and x["N"] == N), None)
                out.append(f"| ideal stack (no motors) | {N:g} | {cell(r)} |"
                           + " |" * (len(Ts) - 1))
                continue
            cells = [cell(next((x for x in rows if x["method"] == method and x["N"] == N
                                and x["T"] == T), None)) for T in Ts]
            out.append(f"| {method} | {N:g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _pitch_roll(row: dict[str, Any], case: str) -> str:
    """A scan row's identified-N error of ``case``, pitch / roll (pitch alone in rows from
    before roll was identified)."""
    roll = row.get(f"{case}_identified_N_roll_relative_error")
    return (_pct(row[f"{case}_identified_N_relative_error"])
            + ("" if roll is None else f" / {_pct(roll)}"))


def hover_push_lag_scan(runs: Path) -> str:
    """Identified ``N_yy`` error against the motor constant, per compensation (hover-push on
    the realistic stack)."""
    m = _load(runs, "hover-push-realistic")
    scan = m.get("motor_lag_scan") or []
    taus = sorted({r["tau_motor_s"] for r in scan if r["tau_motor_s"] is not None})
    out = ["| method | case | " + " | ".join(f"{1e3 * t:g} ms" for t in taus) + " |",
           "| --- | --- |" + " --- |" * len(taus)]
    for method in ("none", "inverse_model", "rotor_speed_feedback"):
        for case in ("small", "big"):
            cells = []
            for t in taus:
                r = next((x for x in scan if x["method"] == method and x["tau_motor_s"] == t),
                         None)
                if r is None:
                    cells.append("—")
                elif r[f"{case}_status"] != "ok":
                    cells.append("diverged")
                else:
                    cells.append(_pitch_roll(r, case))
            out.append(f"| {method} | {case} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def hover_push_mismatch_scan(runs: Path) -> str:
    """Identified ``N`` error (pitch / roll) with the controller's motor model off, and with an
    asymmetric plant (hover-push on the realistic stack)."""
    m = _load(runs, "hover-push-realistic")
    out = ["| method | rotor speeds from | model tau_hat / tau | plant spin-up / spin-down (ms) "
           "| model spin-down | small: N error pitch / roll | big: N error pitch / roll |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in m.get("mismatch_scan") or []:
        cells = []
        for case in ("small", "big"):
            if r[f"{case}_status"] != "ok":
                cells.append("diverged")
                continue
            cells.append(_pitch_roll(r, case))
        model_down = ("matched" if r.get("matched_down") else
                      ("symmetric" if r["plant_tau_down_s"] is not None else "—"))
        out.append(f"| {r['method']} | {r['rotor_speed_source']} | {_f(r['tau_hat_ratio'], 'g')} "
                   f"| {_f(_scaled(r.get('plant_tau_up_s'), 1e3), '.0f')} / "
                   f"{_f(_scaled(r['plant_tau_down_s'], 1e3), '.0f')} | {model_down} | "
                   + " | ".join(cells) + " |")
    return "\n".join(out)


def _case_cell(row: dict[str, Any], case: str) -> str:
    return "diverged" if row[f"{case}_status"] != "ok" else _pitch_roll(row, case)


def hover_push_authority(runs: Path) -> str:
    """The lag scan's compensated points that miss the N tolerance while their command was
    cut, with the vehicle's rotor range and flown again with a wider one (hover-push on the
    realistic stack)."""
    m = _load(runs, "hover-push-realistic")
    scan = m.get("motor_lag_scan") or []
    out = ["| method | motor tau (ms) | rotor range (rad/s) | command cut (small / big) | "
           "small: N error pitch / roll | big: N error pitch / roll |",
           "| --- | --- | --- | --- | --- | --- |"]
    for w in m.get("authority_scan") or []:
        r = next((x for x in scan if x["method"] == w["method"]
                  and x["tau_motor_s"] == w["tau_motor_s"]), None)
        pairs = [(w, (w["omega_min_radps"], w["omega_max_radps"]))]
        if r is not None:
            pairs.insert(0, (r, w["vehicle_rotor_range_radps"] or (None, None)))
        for row, (lo, hi) in pairs:
            cut = " / ".join(_pct(row.get(f"{c}_compensation_cut_fraction"))
                             for c in ("small", "big"))
            out.append(f"| {w['method']} | {_f(_scaled(w['tau_motor_s'], 1e3), 'g')} | "
                       f"{_f(lo, 'g')}-{_f(hi, 'g')} | {cut} | "
                       + " | ".join(_case_cell(row, c) for c in ("small", "big")) + " |")
    return "\n".join(out)


def hover_push_inertia_scan(runs: Path) -> str:
    """``N`` of roll and pitch scanned on the realistic stack: the loop's least stable mode
    about hover (computed before the flight) and the identified ``N`` error."""
    m = _load(runs, "hover-push-realistic")
    out = ["| N roll, pitch (kg m^2) | predicted | least stable mode (1/s) | N error pitch / "
           "roll |", "| --- | --- | --- | --- |"]
    def pred(v: Any) -> str:
        return "—" if v is None else ("stable" if v else "**unstable**")

    for r in m.get("inertia_scan") or []:
        out.append(f"| {_f(r['N_roll_pitch'], 'g')} | {pred(r['small_predicted_stable'])} | "
                   f"{_f(r['small_least_stable_rate_per_s'], '+.2g')} | "
                   f"{_case_cell(r, 'small')} |")
    hv = m.get("heavy_vehicle")
    if hv:
        out += ["", f"A vehicle {_f(hv['mass_factor'], 'g')}x heavier (mass, inertia, `m_d`):",
                "",
                "| case | predicted | least stable mode (1/s) | N error pitch / roll |",
                "| --- | --- | --- | --- |"]
        for c in ("small", "big"):
            out.append(f"| {c} | {pred(hv[f'{c}_predicted_stable'])}"
                       f" | {_f(hv[f'{c}_least_stable_rate_per_s'], '+.2g')} | "
                       f"{_case_cell(hv, c)} |")
    return "\n".join(out)


PAGES = {"hover-push": "hover-push.md", "estimation": "estimation.md", "ceiling": "ceiling.md",
         "robustness": "robustness.md", "variable-impedance": "variable-impedance.md",
         "faults": "faults.md", "controllers": "controllers.md"}
"""The docs page of each experiment (README links)."""


def _claims(runs: Path, folder: str) -> list[dict[str, Any]]:
    path = runs / folder / "metrics.json"
    return json.loads(path.read_text())["claims"] if path.is_file() else []


def _counts(claims: list[dict[str, Any]]) -> str:
    if not claims:
        return "—"
    n = {k: sum(claim_status(c) == k for c in claims) for k in ("holds", "does not hold",
                                                         "not tested")}
    return f"{n['holds']} hold, {n['does not hold']} do not hold, {n['not tested']} not tested"


def _cell_text(text: str) -> str:
    """``text`` safe inside a Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _claim_cell(c: dict[str, Any]) -> str:
    status, measured = claim_status(c), str(c["measured"])
    measured = measured.removeprefix(f"{status}: ")          # the status says it already
    return f"**{status}**: {_cell_text(measured)}"


def readme_claims(runs: Path) -> str:
    """README: per experiment and stack, the counts of its claims, then every claim with its
    status and number on each stack (``metrics.json`` of ``aphi reproduce``)."""
    rows = ["| experiment | ideal stack | realistic stack (rotors, motors, UKF) | page |",
            "| --- | --- | --- | --- |"]
    for name, page in PAGES.items():
        ideal = _claims(runs, name)
        if not ideal:
            raise KeyError(f"{runs / name}/metrics.json is missing")
        rows.append(f"| {name} | {_counts(ideal)} | {_counts(_claims(runs, name + '-realistic'))}"
                    f" | [{name}](docs/{page}) |")
    rows += ["", "| experiment | claim | ideal stack | realistic stack |",
             "| --- | --- | --- | --- |"]
    for name in PAGES:
        ideal = {c["statement"]: c for c in _claims(runs, name)}
        real = {c["statement"]: c for c in _claims(runs, name + "-realistic")}
        for statement in [*ideal, *(x for x in real if x not in ideal)]:
            i, r = ideal.get(statement), real.get(statement)
            rows.append(f"| {name} | {_cell_text(statement)} | "
                        f"{_claim_cell(i) if i else '—'} | {_claim_cell(r) if r else '—'} |")
    return "\n".join(rows)


def _law_name(label: str) -> str:
    return {"idapbc": "IDA-PBC", "idapbc_none": "IDA-PBC, no lag compensation",
            "indi": "INDI"}.get(label, label)


def _law_cell(row: dict[str, Any], case: str) -> str:
    return "diverged" if row.get(f"{case}_status", "ok") != "ok" else _pitch_roll(row, case)


def controllers_hover(runs: Path) -> str:
    """Experiment ``controllers``: each controller on the hover-push cases, both stacks."""
    out = ["| stack | controller | N error small (pitch / roll) | N error big | "
           "settling small (s) | settling big (s) | energy residual small / big |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for folder, stack in (("controllers", "ideal"), ("controllers-realistic", "realistic")):
        m = _load(runs, folder)
        for label in ("idapbc", "idapbc_none", "indi"):
            r = m.get(label)
            if r is None:
                continue
            out.append(f"| {stack} | {_law_name(label)} | {_law_cell(r, 'small')} | "
                       f"{_law_cell(r, 'big')} | {_f(r.get('small_settling_time_s'), '.3f')} | "
                       f"{_f(r.get('big_settling_time_s'), '.3f')} | "
                       f"{_f(r.get('small_energy_balance_residual'), '.2e')} / "
                       f"{_f(r.get('big_energy_balance_residual'), '.2e')} |")
    return "\n".join(out)


def controllers_cutoff(runs: Path) -> str:
    """INDI's filter cut-off against the identified-N error (hover-push), both stacks."""
    ideal = _load(runs, "controllers")["cutoff_scan"]
    real = _load(runs, "controllers-realistic")["cutoff_scan"]
    out = ["| cut-off (Hz) | ideal: small (pitch / roll) | ideal: big | realistic: small | "
           "realistic: big |",
           "| --- | --- | --- | --- | --- |"]
    for a, b in zip(ideal, real, strict=True):
        out.append(f"| {_f(a['cutoff_hz'], 'g')} | {_law_cell(a, 'small')} | "
                   f"{_law_cell(a, 'big')} | {_law_cell(b, 'small')} | {_law_cell(b, 'big')} |")
    return "\n".join(out)


def controllers_lag_scan(runs: Path) -> str:
    """Identified-N error (pitch / roll) against the motor time constant, per controller
    (realistic stack)."""
    scan = _load(runs, "controllers-realistic")["lag_scan"]
    taus = sorted({r["tau_motor_s"] for r in scan if r["tau_motor_s"] is not None})
    labels = list(dict.fromkeys(controller_label(r) for r in scan))
    out = ["| controller | case | " + " | ".join(f"{1e3 * t:g} ms" for t in taus) + " |",
           "| --- | --- |" + " --- |" * len(taus)]
    for label in labels:
        for case in ("small", "big"):
            cells = []
            for t in taus:
                r = next((x for x in scan if x["tau_motor_s"] == t
                          and controller_label(x) == label), None)
                cells.append("—" if r is None else _law_cell(r, case))
            out.append(f"| {_law_name(label)} | {case} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def controllers_ceiling(runs: Path) -> str:
    """Each controller on the ceiling slide's cases, both stacks (built-in physics)."""
    out = ["| stack | controller | case | contact loss | lift-offs | normal force mean (N) | "
           "normal force std (N) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for folder, stack in (("controllers", "ideal"), ("controllers-realistic", "realistic")):
        c = _load(runs, folder).get("ceiling") or {}
        for label, cases in c.items():
            for case, r in cases.items():
                if r["status"] != "ok":
                    out.append(f"| {stack} | {_law_name(label)} | {case} | diverged | — | — | — |")
                    continue
                out.append(f"| {stack} | {_law_name(label)} | {case} | "
                           f"{_pct(r['contact_loss_fraction'])} | {_f(r['n_contact_losses'])} | "
                           f"{_f(r['normal_force_mean_N'], '.2f')} | "
                           f"{_f(r['normal_force_std_N'], '.2f')} |")
    return "\n".join(out)


def controllers_claims(runs: Path) -> str:
    """Experiment ``controllers``: every claim with its status on each stack."""
    ideal = {c["statement"]: c for c in _claims(runs, "controllers")}
    real = {c["statement"]: c for c in _claims(runs, "controllers-realistic")}
    if not ideal or not real:
        raise KeyError(f"{runs}/controllers[-realistic]/metrics.json is missing")
    rows = ["| claim | ideal stack | realistic stack |", "| --- | --- | --- |"]
    for statement in [*ideal, *(x for x in real if x not in ideal)]:
        i, r = ideal.get(statement), real.get(statement)
        rows.append(f"| {_cell_text(statement)} | {_claim_cell(i) if i else '—'} | "
                    f"{_claim_cell(r) if r else '—'} |")
    return "\n".join(rows)


TABLES: dict[str, Callable[[Path], str]] = {
    "controllers-claims": controllers_claims,
    "controllers-hover": controllers_hover,
    "controllers-cutoff": controllers_cutoff,
    "controllers-lag-scan": controllers_lag_scan,
    "controllers-ceiling": controllers_ceiling,
    "readme-claims": readme_claims,
    "lag-closed-form": lag_closed_form,
    "lag-modes": lag_modes,
    "loop-modes": loop_modes,
    "hover-push-lag-scan": hover_push_lag_scan,
    "hover-push-mismatch-scan": hover_push_mismatch_scan,
    "hover-push-authority": hover_push_authority,
    "ceiling-seed-spread": ceiling_seed_spread,
    "hover-push-inertia-scan": hover_push_inertia_scan,
    "performance-peers": performance_peers,
    "performance-guard": performance_guard,
    "performance-reproduce": performance_reproduce,
    "hover-push-cases": hover_push_cases,
    "ceiling-cases": ceiling_cases,
    "ceiling-cross-check": ceiling_cross_check,
    "ceiling-feedforward": ceiling_feedforward,
    "variable-impedance-cases": variable_impedance_cases,
    "faults-table": faults_table,
    "faults-effectiveness": faults_effectiveness,
    "variable-impedance-actuator-port": variable_impedance_actuator_port,
    "estimation-sources": estimation_sources,
    "estimation-closed-loop": estimation_closed_loop,
    "stack-comparison": stack_comparison,
    "hover-push-damping-scan": hover_push_damping_scan,
    "ceiling-condition-scan": ceiling_condition_scan,
    "robustness-studies": robustness_studies,
}


def render(text: str, runs: Path, only: set[str] | None = None) -> str:
    """``text`` with every generated block (or those named in ``only``) rewritten from
    ``runs``."""
    def sub(m: re.Match[str]) -> str:
        name = m.group("name")
        if name not in TABLES:
            raise KeyError(f"unknown generated table {name!r}; known: {sorted(TABLES)}")
        if only is not None and name not in only:
            return m.group(0)
        return m.group(1) + TABLES[name](runs) + "\n" + m.group(4)

    return BLOCK.sub(sub, text)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", type=Path)
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--docs", type=Path, default=DOCS, help="the docs folder (default: this "
                    "repository's)")
    ap.add_argument("--only", nargs="+", default=None, metavar="NAME",
                    help="regenerate only these blocks (e.g. the performance-* tables, which "
                    "read benchmarks/ and not RUNS_DIR)")
    a = ap.parse_args()
    only = None if a.only is None else set(a.only)
    unknown = sorted((only or set()) - set(TABLES))
    if unknown:
        print(f"error: unknown tables {unknown}; known: {sorted(TABLES)}", file=sys.stderr)
        return 2
    # every page is rendered first; only if all render is any written (all pages or none)
    pending: list[tuple[Path, str]] = []
    pages = sorted(a.docs.glob("*.md"))
    if (a.docs.parent / "README.md").is_file():
        pages.append(a.docs.parent / "README.md")           # its claims table
    for page in pages:
        text = page.read_text()
        try:
            new = render(text, a.runs, only)
        except (OSError, ValueError, KeyError, TypeError, IndexError) as exc:
            print(f"error: {page.name}: a table cannot be generated from {a.runs} "
                  f"({type(exc).__name__}: {exc}); no page was changed", file=sys.stderr)
            return 2
        if new != text:
            pending.append((page, new))
    changed = [p.name for p, _ in pending]
    if not a.check:
        for page, new in pending:
            tmp = page.with_name(f".{page.name}.tmp")
            tmp.write_text(new)
            tmp.replace(page)
    print(("would change: " if a.check else "rewrote: ") + (", ".join(changed) or "nothing"))
    return 1 if a.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
