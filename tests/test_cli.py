"""The command line: the hover-push experiment end to end, its metrics keys, bad input."""

import json

import pytest
from typer.testing import CliRunner

from aphi.cli import app

runner = CliRunner()


def test_run_hover_push_writes_metrics_and_figures(tmp_path):
    out = tmp_path / "hp"
    res = runner.invoke(app, ["run", "hover-push", "--out", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "metrics.json").read_text())
    m = data["metrics"]
    for case in ("small", "big"):
        for key in ("N", "settling_time_s", "peak_pitch_rad", "max_position_error_m",
                    "identified_N", "energy_balance_residual"):
            assert key in m[case], key
        assert m[case]["identified_N_relative_error"] < 0.02
    # on the ideal stack both cases settle, the bigger inertia later (Fig. 7)
    assert m["small"]["settling_time_s"] is not None and m["big"]["settling_time_s"] is not None
    assert m["big"]["settling_time_s"] > m["small"]["settling_time_s"]
    assert all(c["status"] == "holds" for c in data["claims"])
    for f in ("pitch_response.png", "position_energy.png", "log_small.parquet",
              "log_big.parquet"):
        assert (out / f).stat().st_size > 1000


@pytest.mark.slow
def test_reproduce_writes_index(tmp_path):
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    page = (tmp_path / "index.html").read_text()
    assert "hover-push/pitch_response.png" in page and "holds" in page
    # hover-push and ceiling again on the realistic stack, side by side
    assert "Ideal versus realistic flight stack" in page
    assert "hover-push-realistic/pitch_response.png" in page
    comparison = json.loads((tmp_path / "stack_comparison.json").read_text())
    assert set(comparison) == {"hover-push", "ceiling", "controllers"}
    row = next(r for r in comparison["hover-push"]
               if r["case"] == "big" and r["metric"] == "identified_N")
    assert isinstance(row["ideal"], float) and isinstance(row["realistic"], float)
    real = json.loads((tmp_path / "ceiling-realistic" / "metrics.json").read_text())
    assert real["run"]["stack"] == "realistic"
    assert real["metrics"]["big"]["estimate_position_rmse_m"] < 2e-3
    # on the 30 ms motors the compensations recover the ideal stack's inertia, settling and
    # energy balance (issue 11's targets), and the report shows them beside 'none'
    hp = json.loads((tmp_path / "hover-push-realistic" / "metrics.json").read_text())
    comp = hp["metrics"]["compensation"]
    ideal_big = comp["ideal stack"]["big"]["settling_time_s"]
    for method in ("inverse_model", "rotor_speed_feedback"):
        for case in ("small", "big"):
            m = comp[method][case]
            assert m["identified_N_relative_error"] < 0.05, (method, case)
            assert m["energy_balance_residual"] <= 0.02, (method, case)
        assert abs(comp[method]["big"]["settling_time_s"] - ideal_big) <= 0.15 * ideal_big
    assert comp["none"]["big"]["identified_N_relative_error"] > 0.1     # the problem itself
    # within 3 % on roll and pitch up to 40 ms with the vehicle's rotors; every compensated
    # point of the 5-60 ms scan that misses 3 % was cut by the rotors' speed range and holds
    # 3 % when flown again with a wider range (the authority, not the compensation)
    tol = 0.03
    assert hp["metrics"]["holds_up_to_tau_s"]["rotor_speed_feedback"] >= 0.04
    wide = {(r["method"], r["tau_motor_s"]): r for r in hp["metrics"]["authority_scan"]}
    for r in hp["metrics"]["motor_lag_scan"]:
        if r["method"] == "none":
            continue
        for case in ("small", "big"):
            errs = [r[f"{case}_identified_N{ax}_relative_error"] for ax in ("", "_roll")]
            if max(errs) < tol:
                continue
            assert r[f"{case}_compensation_cut_fraction"] > 0.0, (r["method"], r["tau_motor_s"])
            w = wide[(r["method"], r["tau_motor_s"])]
            assert max(w[f"{case}_identified_N{ax}_relative_error"]
                       for ax in ("", "_roll")) < tol, (r["method"], r["tau_motor_s"], case)
    robust = [c for c in hp["claims"] if "inertia scan" in c["statement"]
              or "heavier" in c["statement"] or "speed range is the limit" in c["statement"]]
    assert len(robust) == 3 and all(c["status"] == "holds" for c in robust), robust
    row = next(r for r in comparison["hover-push"]
               if r["case"] == "big" and r["metric"] == "identified_N_relative_error")
    assert row["realistic, rotor_speed_feedback"] < 0.05
    assert "realistic, inverse_model" in page
    # the report of every experiment: the claims first, no table without rows
    from test_report_html import _Tables

    parsed = _Tables()
    parsed.feed(page)
    assert parsed.headings[0] == "Claims"
    assert parsed.tables and all(n > 0 for n in parsed.tables), parsed.tables


def test_run_accepts_the_stack_option(tmp_path):
    res = runner.invoke(app, ["run", "hover-push", "--stack", "fancy", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--stack" in res.output


def test_bad_input_exits_nonzero_with_message(tmp_path):
    res = runner.invoke(app, ["run", "hover-push", "--set", "idapbc.m_d=-1",
                              "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "idapbc.m_d" in res.output
    res = runner.invoke(app, ["run", "no-such-experiment"])
    assert res.exit_code == 2 and "unknown experiment" in res.output
    res = runner.invoke(app, ["config", "show", "--set", "idapbc.k_d=50"])
    assert res.exit_code == 0 and "does NOT hold" in res.output


def test_run_estimation_writes_per_source_metrics(tmp_path):
    res = runner.invoke(app, ["run", "estimation", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "metrics.json").read_text())
    for variant in ("white", "biased"):
        m = data["metrics"][variant]
        for src in ("ft_raw", "ft_filtered", "ft_unbiased", "observer", "momentum_observer"):
            for axis in ("f_x", "f_y", "f_z", "tau_x", "tau_y", "tau_z"):
                assert {"rmse", "lag_s", "noise_std"} <= set(m[src][axis])
        # the bias removal is what makes the sensor accurate (Fig. 5)
        assert m["ft_unbiased"]["f_x"]["rmse"] < m["ft_filtered"]["f_x"]["rmse"]
        assert m["ft_unbiased"]["f_x"]["rmse"] < m["observer"]["f_x"]["rmse"]
    assert (tmp_path / "wrench_estimation_biased.png").stat().st_size > 1000
    # where the numbers came from
    from aphi.provenance import config_sha256

    prov = data["run"]["provenance"]
    assert prov["config_sha256"] == config_sha256(data["run"]["config"])
    assert prov["versions"]["aphi"] and prov["command"]
    # the F/T-versus-observer numbers of Fig. 5 (source -> axis -> metric) render with rows
    from aphi.report.html import write_index
    from test_report_html import _Tables

    parsed = _Tables()
    parsed.feed(write_index(tmp_path, {"estimation": tmp_path}).read_text())
    assert parsed.tables and all(n > 0 for n in parsed.tables), parsed.tables
    assert "momentum_observer" in parsed.headings


def test_sweep_command_writes_table_and_figures(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('name = "c"\nscenario = "hover"\nduration_s = 1.0\nchunk_size = 2\n'
                    'metrics = ["rms_position_error_m"]\n'
                    '[[param]]\nkey = "idapbc.k_bar_T"\nvalues = [0.0, 1.0, 2.0]\n')
    res = runner.invoke(app, ["sweep", str(spec), "--out", str(tmp_path / "o"), "--csv"])
    assert res.exit_code == 0, res.output
    for f in ("samples.parquet", "samples.csv", "summary.json",
              "rms_position_error_m_vs_idapbc.k_bar_T.png"):
        assert (tmp_path / "o" / f).exists(), f
    import pyarrow.parquet as pq

    row = pq.read_table(tmp_path / "o" / "samples.parquet").to_pylist()[2]
    res = runner.invoke(app, ["sweep", str(spec), "--sample", "2"])
    assert res.exit_code == 0 and json.loads(res.output) == row      # rerun alone: identical
    spec.write_text('name = "c"\nmetrics = ["nope"]\n[[param]]\nkey = "idapbc.k_d"\n'
                    'values = [1]\n')
    res = runner.invoke(app, ["sweep", str(spec), "--out", str(tmp_path / "p")])
    assert res.exit_code == 2 and "unknown metrics" in res.output


def test_compile_ahead_marks_the_cache_only_when_every_set_compiled(tmp_path, monkeypatch):
    """The cold-cache warm-up: both kernel sets are compiled in child processes at once; the
    cache is marked compiled (for these sources) only when both succeed, and a marked cache
    starts nothing."""
    import aphi._warmup as w

    started: list[list[str]] = []

    class FakeProcess:
        def __init__(self, args, **kw):
            started.append(args)

        def wait(self):
            return self.code

    monkeypatch.setattr(w, "cache_stamp_dir", lambda: tmp_path)
    monkeypatch.setattr(w.subprocess, "Popen", FakeProcess)
    FakeProcess.code = 1
    assert not w.kernels_compiled()
    w.ensure_compiled()
    assert sorted(a[-1] for a in started) == sorted(w.PARTS)
    assert not w.kernels_compiled()                 # a failed set: not marked
    FakeProcess.code = 0
    started.clear()
    w.ensure_compiled()
    assert w.kernels_compiled() and len(started) == len(w.PARTS)
    started.clear()
    w.ensure_compiled()
    assert started == []                            # marked: nothing to do


def test_the_warm_up_compiles_the_loops_own_signatures_first():
    """The warm-up compiles some of the built-in loop's kernels first (the shared ones the
    MuJoCo set reaches last, then the physics), for the types
    ``aphi.sim.loop.warm_up_signatures`` takes from views made in Python, so that the MuJoCo
    set meanwhile compiles the other shared kernels. That only pays if those are the types
    the loop passes. Once both have been compiled into the kernel cache (here or before, in a
    fresh process), each of those kernels' cache index holds one signature: other types would
    have added a second."""
    import subprocess
    import sys

    code = """
from aphi._warmup import _builtin_first
from aphi.config import load_config
from aphi.experiments.ceiling.scenario import case_configs, ceiling_scenario
from aphi.sim.simulator import simulate
from aphi.sim import integrator, measure
c = case_configs(load_config("paper"))["big"]
sc = ceiling_scenario(c)
sc.duration_s = 0.01
_builtin_first(c, sc)
simulate(c, sc)
from aphi.sim import stages
kernels = (integrator.rk4_step, integrator.true_wrench, measure.ft_sample,
           stages._rotor_commands, stages._compensate, stages._schedule_gains)
print([len(f._cache._cache_file._load_index()) for f in kernels])
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[-2:] == ["[1, 1, 1, 1, 1, 1]", ""], r.stdout


def test_config_check_passes_the_paper_and_refuses_an_unstable_loop():
    """`aphi config check`: the paper's gains pass on both stacks; N = 0.06 with the paper's
    tracker is a loop whose linearization about hover has a growing mode (the eigenvalue
    check, not a transfer function): exit 2 with the mode's rate, before anything flies."""
    for stack in ("ideal", "realistic"):
        res = runner.invoke(app, ["config", "check", "--stack", stack])
        assert res.exit_code == 0, res.output
        text = " ".join(res.output.split())
        assert "holds: the loop about hover is internally stable" in text
    res = runner.invoke(app, ["config", "check", "--set",
                              "idapbc.N=[[0.06,0,0],[0,0.06,0],[0,0,0.0274]]"])
    text = " ".join(res.output.split())
    assert res.exit_code == 2, res.output
    assert "does NOT hold: the loop about hover is internally stable" in text
    assert "least stable mode +" in text


def test_run_refuses_a_case_whose_loop_is_unstable_unless_told_to_fly_it(tmp_path):
    """The check of `aphi config check` runs on every case before `aphi run` flies: the
    refusal names the case and the growing mode (exit 2, tested with the bad inputs); the
    API's ``check_stability=False`` (the CLI's --no-stability-check) passes the same
    configuration through every other check."""
    from aphi.config.loader import load_config
    from aphi.experiments.registry import (
        UnstableLoopError,
        check_case_stability,
        prepare_experiment,
    )

    cfg = load_config("paper", ["experiments.hover_push.N_big=[[0.06,0,0],[0,0.06,0],"
                                "[0,0,0.0274]]"])
    with pytest.raises(UnstableLoopError, match=r"hover-push, case big: .*\+0\.03"):
        check_case_stability("hover-push", cfg)
    with pytest.raises(UnstableLoopError):
        prepare_experiment("hover-push", cfg, tmp_path / "hp")
    prepared = prepare_experiment("hover-push", cfg, tmp_path / "hp", check_stability=False)
    prepared.discard()
    assert not (tmp_path / "hp").exists()
    check_case_stability("hover-push", load_config("paper"))          # the paper's: stable


def test_reproduce_refuses_an_unstable_case_before_any_experiment_runs(tmp_path):
    """The stability of every case is checked after the kernels are compiled ahead and
    before the first experiment: exit 2 naming the case, nothing written."""
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path / "r"), "--set",
                              "experiments.hover_push.N_big=[[0.06,0,0],[0,0.06,0],"
                              "[0,0,0.0274]]"])
    assert res.exit_code == 2, res.output
    assert "hover-push, case big" in res.output and "unstable about hover" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_parallel_reproduce_stops_every_worker_at_the_first_failure(tmp_path):
    """`aphi reproduce --jobs 2`: the experiments run in worker processes; the first that
    diverges stops the others, the error names it (exit 1), and nothing is written."""
    # --no-stability-check: the linearization would refuse this loop before it flies
    res = runner.invoke(app, ["reproduce", "--jobs", "2", "--out", str(tmp_path / "r"),
                              "--no-stability-check", "--set", "idapbc.K_p=[1e5, 1e5, 1e5]",
                              "--set", "experiments.hover_push.duration_s=2"])
    assert res.exit_code == 1, res.output
    assert "Euler singularity" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == []
