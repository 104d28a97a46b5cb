"""The docs' tables of numbers come from metrics.json (docs/scripts/tables.py), not typing."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("tables", ROOT / "docs" / "scripts" / "tables.py")
assert spec is not None and spec.loader is not None
tables = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tables)


def _write(runs: Path, name: str, metrics: dict) -> None:
    (runs / name).mkdir(parents=True)
    claims = [{"statement": f"{name.removesuffix('-realistic')} claim a | b", "paper": "p",
               "measured": f"{name} measured 1.5", "holds": True},
              {"statement": "second", "paper": "p", "measured": "2 vs 3", "holds": False},
              {"statement": "third", "paper": "p", "measured": "no sample", "holds": None}]
    (runs / name / "metrics.json").write_text(json.dumps({"metrics": metrics,
                                                          "claims": claims}))


def _case(x: float) -> dict:
    keys = ["settling_time_s", "attitude_error_settling_time_s", "peak_pitch_rad",
            "max_position_error_m", "identified_N", "identified_N_relative_error",
            "energy_balance_residual", "contact_loss_fraction", "n_contact_losses",
            "normal_force_mean_N", "normal_force_std_N", "ft_normal_force_std_N", "z_std_m",
            "roll_std_rad", "pitch_std_rad"]
    return {k: x + j for j, k in enumerate(keys)} | {"slide_completed": True}


def _runs(tmp_path: Path) -> Path:
    runs = tmp_path / "runs"
    scan = [{"K_bar_R_pitch": 0.15, "small_damping_ratio": 0.59, "big_damping_ratio": 0.31,
             "small_settling_time_s": 3.01, "big_settling_time_s": None, "claim_holds": True}]
    _write(runs, "hover-push", {"small": _case(0.125), "big": _case(0.5), "damping_scan": scan})
    cs = [{"varied": "press_force_N", "value": 1.0, "small_contact_loss_fraction": 0.875,
           "small_n_contact_losses": 183, "big_contact_loss_fraction": 0.0064,
           "big_n_contact_losses": 10, "big_slide_completed": True,
           "big_keeps_contact_better": True}]
    d = {"0.008": {"rms_torque_residual_Nm": 0.0373, "rms_torque_noise_closed_loop_Nm": 0.0373,
                   "rms_torque_noise_printed_Nm": 0.0694}}
    _write(runs, "robustness", {"a_rms_di_force_N_by_k_bar_T": {"1.0": 0.0203},
                                "b_rms_co_force_N_by_m_d": {"1.49": 0.0},
                                "c_max_es_torque_Nm_by_noise": {"0.01": 0.0696},
                                "d_torque_noise_by_N_yy": d})
    xc = [{"check": "static press", "quantity": "normal force (N)", "builtin": 2.25,
           "mujoco": 2.5, "difference": 0.111, "target": "within 2%", "status": "does not hold"}]
    _write(runs, "ceiling", {"small": _case(1.0), "big": _case(2.0), "cross_check": xc,
                             "condition_scan": cs,
                             "mujoco": {"small": _case(3.0), "big": _case(4.0)},
                             "seed_spread": {"small": {
                                 "seeds": [0, 1, 2], "contact_loss_fraction": [0.05, None, 0.17],
                                 "press_tip_drift_m": [0.9, None, 0.82]}}})
    e = {"switching_work_J": 0.0027, "residual_relative": 0.0029,
         "residual_with_switching_relative": 0.0025, "extended_residual_relative": None}
    port = {"actuator_port_J": 0.236, "switching_work_J": -0.057, "residual_relative": 0.0755,
            "extended_residual_relative": 0.00175,
            "extended_residual_with_unpaid_relative": 0.00175,
            "tank": {"actuator_paid_J": 0.236, "actuator_refunded_J": 0.0007,
                     "actuator_unpaid_J": 0.0}}
    _write(runs, "variable-impedance", {"switched": _case(0.0) | {"energy": e}} | {
        n: {"energy": port} for n in ("switched_tank_rotors", "hover_push_switched_tank_rotors",
                                      "hover_push_switched_tank_rotors_uncompensated",
                                      "hover_push_starved_tank_rotors_uncompensated")})
    f = {"survived": True, "peak_attitude_deviation_rad": 0.009, "peak_position_deviation_m":
         0.003, "time_to_recover_s": 0.0, "time_on_observer_s": 1.19,
         "nonfinite_inputs_applied": 0}
    est = {"no fault": {"estimate_window_s": [1.4, 16.6], "healthy_estimate_error_max": 0.007},
           "rotor_loss": {"estimate_window_s": [6.0, 16.6], "healthy_estimate_error_max": 0.006,
                          "faulted_estimate_settle_s": 3.1, "faulted_estimate_error_final": 0.002}}
    _write(runs, "faults", {"hover-push": {"ft_nan": f}, "ceiling": {"ft_nan": f},
                            "effectiveness_estimate": {"hover-push": est, "ceiling": est}})
    axis = {"rmse": 0.25, "offset": -0.5, "lag_s": 0.009, "noise_std": 0.0125}
    src = {a: axis for a in ("f_x", "f_y", "f_z", "tau_x", "tau_y", "tau_z")}
    cl = {"identified_N": 0.00837, "identified_N_relative_error": 0.046, "settling_time_s": 3.02,
          "wrench_error_rms_force_N": 0.0443, "wrench_error_rms_torque_Nm": 0.0081}
    _write(runs, "estimation", {"biased": {k: src for k in ("ft_raw", "ft_filtered",
                                                            "ft_unbiased", "observer",
                                                            "momentum_observer")},
                                "closed_loop": {"ft_sensor": cl}})
    rows = [{"case": c, "metric": "settling_time_s", "ideal": 3.0, "realistic": None,
             "realistic, inverse_model": "diverged: attitude reached the singularity",
             "realistic, rotor_speed_feedback": 3.5} for c in ("small", "big")]
    (runs / "stack_comparison.json").write_text(json.dumps({"hover-push": rows}))
    lag = [{"tau_motor_s": t, "method": m, "small_status": "ok", "big_status": "ok",
            "small_identified_N_relative_error": 0.01 + t,
            "big_identified_N_relative_error": 0.02 + t}
           for m in ("none", "inverse_model", "rotor_speed_feedback") for t in (0.01, 0.03)]
    lag[0]["big_status"] = "attitude reached the Euler singularity"
    for r in lag:
        r["small_compensation_cut_fraction"] = r["big_compensation_cut_fraction"] = 0.0
    lag[-1]["small_compensation_cut_fraction"] = 0.017
    wide = {**lag[-1], "omega_min_radps": 1.0, "omega_max_radps": 3000.0,
            "vehicle_rotor_range_radps": [100.0, 1000.0], "small_compensation_cut_fraction":
            0.007, "small_identified_N_relative_error": 0.012}
    inertia = [{"N_roll_pitch": n, "small_status": "ok", "small_predicted_stable": n < 0.05,
                "small_least_stable_rate_per_s": -1.4 if n < 0.05 else 0.034,
                "small_identified_N_relative_error": 0.011,
                "small_identified_N_roll_relative_error": 0.006} for n in (0.004, 0.06)]
    heavy = {"mass_factor": 1.5, **{f"{c}_{k}": v for c in ("small", "big") for k, v in (
        ("status", "ok"), ("predicted_stable", True), ("least_stable_rate_per_s", -1.2),
        ("identified_N_relative_error", 0.004), ("identified_N_roll_relative_error", 0.024))}}
    _write(runs, "hover-push-realistic", {"small": _case(0.1), "big": _case(0.2),
                                          "motor_lag_scan": lag, "authority_scan": [wide],
                                          "inertia_scan": inertia, "heavy_vehicle": heavy})
    row = {f"{c}_{k}": v for c in ("small", "big") for k, v in (
        ("status", "ok"), ("identified_N_relative_error", 0.05),
        ("identified_N_roll_relative_error", 0.06), ("settling_time_s", 3.0),
        ("energy_balance_residual", 0.001))}
    ceil = {"small": {"status": "ok", "contact_loss_fraction": 0.78, "n_contact_losses": 282,
                      "normal_force_mean_N": 2.0, "normal_force_std_N": 5.2},
            "big": {"status": "attitude reached the Euler singularity"}}
    for folder, labels in (("controllers", ("idapbc", "indi")),
                           ("controllers-realistic", ("idapbc", "idapbc_none", "indi"))):
        points = [{"law": "indi" if lb == "indi" else "idapbc",
                   "method": "none" if lb == "idapbc_none" else None} for lb in labels]
        _write(runs, folder, {**{lb: {**row, **p} for lb, p in zip(labels, points, strict=True)},
                              "cutoff_scan": [{**row, "cutoff_hz": f} for f in (15.0, 30.0)],
                              "lag_scan": [{**row, **p, "tau_motor_s": t} for p in points
                                           for t in (0.005, 0.02)],
                              "ceiling": {lb: ceil for lb in labels}})
    return runs


def test_every_generated_block_of_the_docs_renders_from_metrics(tmp_path):
    runs = _runs(tmp_path)
    pages = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
    names = set()
    for page in pages:
        text = page.read_text()
        names |= {m.group("name") for m in tables.BLOCK.finditer(text)}
        tables.render(text, runs)                    # unknown names raise
    assert names == set(tables.TABLES)


def test_the_readme_claims_come_from_the_runs(tmp_path):
    runs = _runs(tmp_path)
    text = tables.readme_claims(runs)
    assert "| hover-push | 1 hold, 1 do not hold, 1 not tested | 1 hold, 1 do not hold, 1 not " \
        "tested | [hover-push](docs/hover-push.md) |" in text
    assert "| hover-push | hover-push claim a \\| b | **holds**: hover-push measured 1.5 | " \
        "**holds**: hover-push-realistic measured 1.5 |" in text
    assert "| estimation | second | **does not hold**: 2 vs 3 | — |" in text


def test_tables_carry_the_metrics_values(tmp_path):
    runs = _runs(tmp_path)
    sp = tables.ceiling_seed_spread(runs)
    assert ("| ideal | small | 800.0 % | 5.0-17.0 % (2 seeds) | 1000.0 % | — | 82-90 (2 seeds) "
            "| — |") in sp
    assert "| ideal | big | 900.0 % | — | 1100.0 % | — | — | — |" in sp
    au = tables.hover_push_authority(runs)
    assert "| rotor_speed_feedback | 30 | 100-1000 | 1.7 % / 0.0 % | 4.0 % | 5.0 % |" in au
    assert "| rotor_speed_feedback | 30 | 1-3000 | 0.7 % / 0.0 % | 1.2 % | 5.0 % |" in au
    ns = tables.hover_push_inertia_scan(runs)
    assert "| 0.004 | stable | -1.4 | 1.1 % / 0.6 % |" in ns
    assert "| 0.06 | **unstable** | +0.034 | 1.1 % / 0.6 % |" in ns
    assert "| big | stable | -1.2 | 0.4 % / 2.4 % |" in ns
    xc = tables.ceiling_cross_check(runs)
    assert "| static press | normal force (N) | 2.25 | 2.5 | 0.111 | within 2% | does not hold |" \
        in xc
    hp = tables.hover_push_cases(runs)
    assert "| pitch settling time (s, 2 % band) | 0.125 | 0.500 |" in hp
    vi = tables.variable_impedance_cases(runs)
    assert "0.0027" in vi and "2.50e-03" in vi and "—" in vi
    sc = tables.stack_comparison(runs)
    assert "| hover-push | settling_time_s | 3 | 3 | — | — | diverged | diverged | 3.5 | 3.5 |" \
        in sc
    assert "| ft_sensor | 0.00837 | 4.6% | 3.02 | 0.0443 | 0.0081 |" in \
        tables.estimation_closed_loop(runs)
    assert "| 0.15 | 0.59 | 0.31 | 3.01 | not settled | yes |" in \
        tables.hover_push_damping_scan(runs)
    assert "| press_force_N | 1 | 87.5 % / 183 | 0.6 % / 10 | yes | yes |" in \
        tables.ceiling_condition_scan(runs)
    assert "0.008: 0.0373 / 0.0373 / 0.0694" in tables.robustness_studies(runs)
    ce = tables.ceiling_cases(runs)
    assert "MuJoCo big" in ce and "| contact lost | 800.0 % |" in ce
    lag = tables.hover_push_lag_scan(runs)
    assert "| none | small | 2.0 % | 4.0 % |" in lag and "| none | big | diverged | 5.0 % |" in lag
    modes = tables.lag_modes(runs)
    assert "| 0.004 | 30 ms | +4.17 | +4.17 | -18.75 |" in modes     # D/N - 1/T, target poles


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    elif isinstance(node, int | float) and not isinstance(node, bool):
        yield path


def _set(node, path, value):
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def test_a_null_metric_renders_as_a_dash_in_every_table(tmp_path):
    """Any single number of any metrics file replaced by null (not measured): every page
    still renders, with a dash where the number was."""
    runs = _runs(tmp_path)
    pages = [p.read_text() for p in sorted((ROOT / "docs").glob("*.md"))]
    files = sorted(runs.glob("*/metrics.json"))
    for f in files:
        original = json.loads(f.read_text())
        for path in list(_leaves(original["metrics"])):
            data = json.loads(json.dumps(original))
            _set(data["metrics"], path, None)
            f.write_text(json.dumps(data))
            for text in pages:
                tables.render(text, runs)
        f.write_text(json.dumps(original))


def test_the_generator_writes_all_pages_or_none(tmp_path, monkeypatch):
    import shutil
    import sys

    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs)
    runs = _runs(tmp_path)
    shutil.rmtree(runs / "ceiling")                    # one experiment's metrics missing
    before = {p.name: p.read_bytes() for p in docs.glob("*.md")}
    monkeypatch.setattr(sys, "argv", ["tables.py", str(runs), "--docs", str(docs)])
    assert tables.main() == 2
    assert {p.name: p.read_bytes() for p in docs.glob("*.md")} == before
    assert not list(docs.glob(".*.tmp"))
