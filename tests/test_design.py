"""``aphi design``: risk measures and the Pareto front against their definitions, the metrics
against the log, a study killed half-way and resumed against a straight run, front points
re-run alone, the chosen design as a loadable configuration, and bad specs refused before any
work."""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from aphi.cli import app
from aphi.config import ConfigError, load_config
from aphi.design import evaluate, load_design_spec, pareto_front, risk, run_design
from aphi.design.spec import candidate_config, nominal_config, scenario_draws
from aphi.report.ownership import MANIFEST, sha256_file

runner = CliRunner()

SPEC = """
name = "t"
base = "paper"
overrides = ["experiments.ceiling.approach_s=1.0", "experiments.ceiling.settle_s=0.3",
             "experiments.ceiling.slide_speed_mps=0.6"]
seed = 3
trials = 8
population = 4
scenarios = 2
holdout_scenarios = 2
risk = "mean"
objectives = ["normal_force_rmse_N", "contact_loss_fraction"]
verify_engines = ["builtin"]
verify_stacks = ["ideal", "realistic"]

[constraints]
min_decay_rate_per_s = 0.0

[[variable]]
key = "idapbc.N"
elements = [[0, 0], [1, 1]]
low = 0.003
high = 0.03
log = true

[[variable]]
key = "idapbc.k_d"
low = 0.2
high = 2.0

[[uncertainty]]
key = "vehicle.m"
relative = 0.05

[[uncertainty]]
key = "contact.stiffness_N_per_m"
relative = 0.3
"""


@pytest.fixture
def spec_file(tmp_path):
    f = tmp_path / "d.toml"
    f.write_text(SPEC)
    return f


def test_risk_measures_match_their_definitions():
    x = np.arange(1.0, 11.0)                     # 1 .. 10
    assert risk(x, "mean") == 5.5
    # the 0.9 quantile, linear interpolation: position 0.9 * 9 = 8.1 -> 9 + 0.1 * (10 - 9)
    assert risk(x, "worst_decile") == pytest.approx(9.1, abs=1e-12)
    assert risk(x, "cvar10") == 10.0             # the worst ceil(10 / 10) = 1 value
    assert risk(np.arange(1.0, 21.0), "cvar10") == 19.5   # the worst 2 of 20
    assert risk(np.arange(1.0, 32.0), "cvar10") == np.mean([28.0, 29.0, 30.0, 31.0])
    # rows: one measure per row
    assert np.allclose(risk(np.vstack([x, 2 * x]), "mean"), [5.5, 11.0])


def test_the_front_is_the_set_no_feasible_point_dominates():
    rng = np.random.default_rng(0)
    v = rng.random((200, 2))
    feasible = rng.random(200) < 0.7
    got = set(pareto_front(v, feasible).tolist())
    # the 2-D definition by a sweep: sorted by the first objective, a feasible point is on
    # the front when its second objective is below every one before it
    want, best = set(), math.inf
    for i in sorted(np.nonzero(feasible)[0], key=lambda i: (v[i, 0], v[i, 1])):
        if v[i, 1] < best:
            want.add(int(i))
            best = v[i, 1]
    assert got == want
    assert not (got & set(np.nonzero(~feasible)[0].tolist()))


def test_candidates_get_the_variables_the_draws_and_the_same_scenarios(spec_file):
    spec = load_design_spec(spec_file)
    nom = nominal_config(spec)
    draws = scenario_draws(spec)
    again = scenario_draws(spec)                             # the same for every candidate
    assert [d["seed"] for d in draws] == [d["seed"] for d in again]
    assert all(np.array_equal(a, b) for d, e in zip(draws, again, strict=True)
               for a, b in zip(d["u"], e["u"], strict=True))
    assert draws[0]["seed"] != scenario_draws(spec, holdout=True)[0]["seed"]
    c = candidate_config(spec, {"idapbc.N[0,0]": 0.011, "idapbc.k_d": 0.7}, draws[0], nom)
    assert c.idapbc.N[0, 0] == c.idapbc.N[1, 1] == 0.011
    assert c.idapbc.N[2, 2] == nom.idapbc.N[2, 2]
    assert c.idapbc.k_d == 0.7
    r = draws[0]["u"]
    assert c.vehicle.m == pytest.approx(nom.vehicle.m * (1 + 0.05 * (2 * r[0][0] - 1)))
    assert c.contact.stiffness_N_per_m == pytest.approx(
        nom.contact.stiffness_N_per_m * (1 + 0.3 * (2 * r[1][0] - 1)))
    assert c.seed == draws[0]["seed"]
    assert c.rates.physics_hz == nom.experiments.ceiling.physics_hz   # the task's settings


@pytest.mark.parametrize("engine", ["builtin", pytest.param("mujoco", marks=pytest.mark.mujoco)])
def test_the_force_error_is_the_rms_over_the_contact_window(spec_file, engine):
    from aphi.config.explicit import set_path
    from aphi.design.evaluate import _group_metrics
    from aphi.experiments.ceiling.scenario import ceiling_scenario, phases
    from aphi.sim.mujoco_backend import simulate_mujoco
    from aphi.sim.simulator import simulate

    spec = load_design_spec(spec_file)
    cfg = candidate_config(spec, {"idapbc.N[0,0]": 0.014, "idapbc.k_d": 1.0})
    # the metrics the design reads in that engine, against that engine's log read here
    (m,) = _group_metrics([cfg], engine)
    if engine == "mujoco":
        set_path(cfg, "physics", "mujoco")
        log = simulate_mujoco(cfg, ceiling_scenario(cfg))
    else:
        log = simulate(cfg, ceiling_scenario(cfg))
    ph, t = phases(cfg), log.t
    touch = t[np.nonzero((log["penetration"] > 0) & (t <= ph["slide_end"]))[0][0]]
    win = (t >= max(ph["slide_start"], touch)) & (t <= ph["slide_end"])
    f = log["f_normal"][win]
    F = cfg.experiments.ceiling.press_force_N
    assert m["normal_force_rmse_N"] == pytest.approx(np.sqrt(np.mean((f - F) ** 2)), rel=1e-9)
    assert m["contact_loss_fraction"] == pytest.approx(1.0 - np.mean(log["penetration"][win] > 0))
    # the force kept over 99 % of the same window (at least 1 % of its samples at or below
    # it, at most 1 % and one sample strictly below), under the pressing force, which is the
    # slide's mean normal force (statics)
    p1 = m["normal_force_p1_N"]
    assert np.mean(f <= p1) >= 0.01 and np.mean(f < p1) <= 0.01 + 1.0 / f.size
    # this fast slide loses contact over more than 1 % of the window: the samples without
    # contact count (as 0 N), so the force kept over 99 % of it is none
    assert m["contact_loss_fraction"] > 0.01 and p1 == 0.0
    assert f.min() <= p1 < F == pytest.approx(f.mean(), rel=0.05)


def test_mujoco_runs_in_worker_processes_give_each_run_its_own_metrics(spec_file, monkeypatch):
    from aphi.design.evaluate import _group_metrics, _mujoco_metrics

    spec = load_design_spec(spec_file)
    cfgs = [candidate_config(spec, {"idapbc.N[0,0]": n, "idapbc.k_d": 1.0})
            for n in (0.004, 0.025)]
    monkeypatch.setattr("aphi.sim.loop.threads", lambda: 2)
    pooled = _group_metrics(cfgs, "mujoco")              # two worker processes
    alone = [_mujoco_metrics("ceiling", c) for c in cfgs]           # here, one after the other
    assert pooled == alone
    assert pooled[0] != pooled[1]          # two designs, two results (in the runs' order)


def _rows(path):
    t = pq.read_table(path).to_pylist()
    return sorted(t, key=lambda r: r["trial"])


def test_a_study_killed_half_way_and_resumed_gives_the_straight_runs_front(spec_file, tmp_path,
                                                                            monkeypatch):
    spec = load_design_spec(spec_file)
    straight = run_design(spec, tmp_path / "straight")
    import aphi.design.study as study

    calls = {"n": 0}
    real = study.evaluate

    def dies_in_the_second_generation(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(study, "evaluate", dies_in_the_second_generation)
    with pytest.raises(KeyboardInterrupt):
        run_design(spec, tmp_path / "killed")
    monkeypatch.setattr(study, "evaluate", real)
    with pytest.raises(ConfigError, match="--resume"):
        run_design(spec, tmp_path / "killed")
    # a study an earlier aphi started: its spec.json lacks the entries added since (each at
    # its default here, which leaves the search as it was); it resumes
    stored = tmp_path / "killed" / "spec.json"
    old = json.loads(stored.read_text())
    old.pop("verify_stacks")                       # (at its default in SPEC, as are:)
    old["constraints"].pop("max_contact_loss_fraction")
    stored.write_text(json.dumps(old))
    manifest = tmp_path / "killed" / MANIFEST
    man = json.loads(manifest.read_text())
    man["files"]["spec.json"] = {"bytes": stored.stat().st_size, "sha256": sha256_file(stored)}
    manifest.write_text(json.dumps(man))
    with pytest.raises(ConfigError, match="different design spec"):
        run_design(spec.model_copy(update={"seed": 4}), tmp_path / "killed", resume=True)
    resumed = run_design(spec, tmp_path / "killed", resume=True)
    a, b = _rows(tmp_path / "straight" / "trials.parquet"), _rows(tmp_path / "killed" /
                                                                    "trials.parquet")
    assert len(a) == spec.trials and a == b
    assert straight.front == resumed.front and straight.chosen == resumed.chosen
    assert straight.front, "the tiny study found no feasible design"

    # every front point, re-run alone, gives its numbers and satisfies every constraint
    names = [v.name for v in spec.variable]
    for row in straight.front:
        (ev,) = evaluate(spec, [{n: row[n] for n in names}])
        assert [ev.objectives[o] for o in spec.objectives] == \
            [row[o] for o in spec.objectives]
        assert [list(ev.intervals[o]) for o in spec.objectives] == \
            [[row[f"{o}_ci_low"], row[f"{o}_ci_high"]] for o in spec.objectives]
        assert ev.feasible

    # ... and so through the command line, as a user checks a front point
    for row in straight.front:
        res = runner.invoke(app, ["design", str(spec_file), "--out", str(tmp_path / "straight"),
                                  "--trial", str(row["trial"])])
        assert res.exit_code == 0, res.output
        again = json.loads(res.output)
        assert again["same_as_stored"] and again["feasible"]
    res = runner.invoke(app, ["design", str(spec_file), "--out", str(tmp_path / "straight"),
                              "--trial", str(spec.trials)])
    assert res.exit_code == 2 and "--trial must be one of" in res.output
    res = runner.invoke(app, ["design", str(spec_file), "--out", str(tmp_path / "straight"),
                              "--trial", "0", "--workers", "2"])
    assert res.exit_code == 2 and "takes no --resume" in res.output

    # the chosen design loads as a configuration, with its gains
    chosen = load_config(str(tmp_path / "straight" / "chosen.toml"))
    assert chosen.idapbc.k_d == straight.chosen["idapbc.k_d"]
    assert chosen.idapbc.N[0, 0] == chosen.idapbc.N[1, 1] == straight.chosen["idapbc.N[0,0]"]
    v = json.loads((tmp_path / "straight" / "verification.json").read_text())
    assert v["scenarios"] == spec.holdout_scenarios
    assert [(c["engine"], c["stack"]) for c in v["cells"]] == [("builtin", "ideal"),
                                                               ("builtin", "realistic")]
    assert len(v["claims"]) == 2 * 3
    for cell in v["cells"]:
        held = cell["claims"][0]           # the constraints on the held-out scenarios
        assert held["verdict"] == ("holds" if cell["chosen"]["feasible"] else "does not hold")
        assert all((c["engine"], c["stack"]) == (cell["engine"], cell["stack"])
                   for c in cell["claims"])
    # the stability constraint: in the search on both stacks, in each cell on its own
    assert all(r["constraint_decay_rate"] <= 0.0 for r in straight.front)
    assert all("decay_rate" in cell[d]["constraints"] for cell in v["cells"]
               for d in ("chosen", "paper_big_N"))
    # the rotor-saturation limit applies where the rotors are modelled, and only there
    assert "rotor_saturation_fraction" not in v["cells"][0]["chosen"]["constraints"]
    assert "rotor_saturation_fraction" in v["cells"][1]["chosen"]["constraints"]
    assert {c["verdict"] for c in v["claims"]} <= {"holds", "does not hold", "not tested"}


def _spec_with(tmp_path, old, new):
    text = SPEC.replace(old, new)
    assert text != SPEC
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize(("old", "new", "message"), [
    ('key = "idapbc.k_d"', 'key = "idapbc.k_dd"', "unknown config entry"),
    ("low = 0.2\nhigh = 2.0", "low = 2.0\nhigh = 2.0", "the range is empty"),
    ("trials = 8", "trials = 0", "trials"),
    ("trials = 8", "trials = 6", "multiple of population"),
    ('objectives = ["normal_force_rmse_N"', 'objectives = ["force_rms"', "unknown objectives"),
    ("elements = [[0, 0], [1, 1]]", "elements = [[0, 3]]", "not in its shape"),
    ("low = 0.003", "low = 0.0", "log = true needs low > 0"),
    ("min_decay_rate_per_s = 0.0", "max_rotor_saturation_fraction = 0.01",
     "needs the rotor model"),
    ("min_decay_rate_per_s = 0.0", "min_decay_rate_per_s = -1.0", "min_decay_rate_per_s"),
    ('key = "vehicle.m"\nrelative = 0.05', 'key = "vehicle.m"\nrelative = 0.05\nabsolute = 0.1',
     "give relative or absolute"),
    # no point of the box satisfies Remark 1 (K_bar_R - k_d N positive definite)
    ("low = 0.2\nhigh = 2.0", "low = 400.0\nhigh = 900.0", "satisfies Remark 1"),
    ('verify_engines = ["builtin"]', 'verify_engines = []', "verify_engines"),
    ('verify_stacks = ["ideal", "realistic"]', 'verify_stacks = ["ideal", "ideal"]',
     "verify_stacks"),
    # the slide's mean normal force is about the pressing force: its 1st percentile cannot
    # stay above it
    ("min_decay_rate_per_s = 0.0", "min_normal_force_p1_N = 2.0", "below the pressing force"),
    ("min_decay_rate_per_s = 0.0", "min_normal_force_p1_N = -0.1", "min_normal_force_p1_N"),
])
def test_bad_specs_are_refused_before_any_work_naming_the_field(tmp_path, old, new, message):
    f = _spec_with(tmp_path, old, new)
    with pytest.raises(ConfigError, match=message):
        load_design_spec(f)
    out = tmp_path / "out"
    res = runner.invoke(app, ["design", str(f), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert not out.exists()


def test_a_base_that_breaks_remark1_with_no_variable_on_it_is_refused(tmp_path):
    # no variable touches N, k_d or K_bar_R, and the base's k_d breaks Remark 1
    head = SPEC.split("[[variable]]")[0].replace(
        "overrides = [", 'overrides = ["idapbc.k_d=500.0", ')
    f = tmp_path / "bad.toml"
    f.write_text(head + '[[variable]]\nkey = "idapbc.k_bar_T"\nlow = 1.0\nhigh = 3.0\n')
    with pytest.raises(ConfigError, match="the base's gains break Remark 1"):
        load_design_spec(f)


def test_a_verification_mujoco_cannot_run_is_refused_before_the_search(tmp_path):
    # MuJoCo reads the F/T sensor at the control rate: a spec whose verification would stop
    # at the MuJoCo cell after the whole search is refused at load
    text = (SPEC.replace('verify_engines = ["builtin"]', 'verify_engines = ["builtin", "mujoco"]')
            .replace("overrides = [", 'overrides = ["sensing.ft_sensor.rate_hz=500", '))
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match="verify_engines: on the ideal stack"):
        load_design_spec(f)
    f.write_text(text.replace('"builtin", "mujoco"]', '"builtin"]'))
    load_design_spec(f)                   # the built-in loop reads it at its own rate


def test_a_folder_aphi_did_not_write_is_refused(spec_file, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".env").write_text("SECRET=1")
    res = runner.invoke(app, ["design", str(spec_file), "--out", str(out)])
    assert res.exit_code == 2
    assert "not empty" in res.output
    assert (out / ".env").read_text() == "SECRET=1"
    assert sorted(p.name for p in out.iterdir()) == [".env"]


def test_a_storage_that_cannot_be_opened_is_refused_before_any_work(spec_file, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SPEC.replace('risk = "mean"', f'risk = "mean"\nstorage = '
                                                f'"sqlite:///{tmp_path}/no/such/dir/s.db"'))
    with pytest.raises(ConfigError, match=r"storage.*folder does not exist"):
        load_design_spec(f)
    # a server on loopback that is not there (or whose driver is not installed)
    f.write_text(SPEC.replace('risk = "mean"', 'risk = "mean"\n'
                                               'storage = "postgresql://aphi@127.0.0.1:9/none"'))
    out = tmp_path / "out"
    res = runner.invoke(app, ["design", str(f), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert "cannot be opened" in res.output
    assert not out.exists()


def test_a_study_in_a_storage_of_its_own_is_not_continued_without_resume(spec_file, tmp_path):
    db = tmp_path / "shared.db"
    f = tmp_path / "s.toml"
    f.write_text(SPEC.replace("trials = 8", "trials = 4")
                 .replace('risk = "mean"', f'risk = "mean"\nstorage = "sqlite:///{db}"'))
    spec = load_design_spec(f)
    first = run_design(spec, tmp_path / "a")
    assert db.is_file() and not (tmp_path / "a" / "study.db").exists()
    assert first.n_trials == 4
    with pytest.raises(ConfigError, match="already holds a study"):
        run_design(spec, tmp_path / "b")
    again = run_design(spec, tmp_path / "b", resume=True)    # nothing left to run
    assert again.front == first.front


def test_the_example_spec_loads_as_documented():
    from pathlib import Path

    spec = load_design_spec(Path(__file__).resolve().parents[1] / "examples" /
                            "design_ceiling.toml")
    assert (spec.generations, spec.population, spec.scenarios) == (10, 40, 32)
    assert [v.name for v in spec.variable] == ["idapbc.N[0,0]", "idapbc.k_d",
                                               "idapbc.K_bar_R[0,0]"]
    spec = load_design_spec(Path(__file__).resolve().parents[1] / "examples" /
                            "design_ceiling_wide.toml")
    assert (spec.generations, spec.population, spec.scenarios) == (10, 40, 32)
    assert [v.name for v in spec.variable] == [
        "idapbc.N[0,0]", "idapbc.k_d", "idapbc.K_bar_R[0,0]", "idapbc.K_p[0,0]", "idapbc.m_d",
        "idapbc.k_bar_T", "tracker.K_p_pos[2]", "tracker.K_d_pos[2]"]
    assert spec.constraints.max_contact_loss_fraction == 0.01
    spec = load_design_spec(Path(__file__).resolve().parents[1] / "examples" /
                            "design_ceiling_realistic.toml")
    assert (spec.generations, spec.population, spec.scenarios) == (10, 40, 32)
    assert spec.stack == "realistic" and spec.saturation_limit == 0.005
    assert [v.name for v in spec.variable][8:] == [
        "tracker.K_p_pos[0]", "tracker.K_d_pos[0]", "experiments.ceiling.tracker_K_i_pos[0]"]
    assert spec.constraints.min_normal_force_p1_N == 0.5
    spec = load_design_spec(Path(__file__).resolve().parents[1] / "examples" /
                            "design_hover_push.toml")
    assert (spec.task, spec.stack, spec.verify_engines) == ("hover_push", "realistic",
                                                             ["builtin"])
    assert spec.stability_stacks == ("realistic",) and spec.saturation_limit == 0.01


def test_the_stability_constraint_sees_the_realistic_loop_grow_on_slow_motors(tmp_path):
    """Without lag compensation a big N on 60 ms motors limit-cycles (its linearized loop has
    a mode outside the unit circle; the actuator-compensation tests): searched on the ideal
    stack, where that loop is stable, the constraint on the realistic stack (verified there)
    marks that candidate infeasible; with the compensation the same candidate is feasible."""
    from aphi.config.check import slowest_decay_rate
    from aphi.config.stacks import with_stack
    from aphi.design.evaluate import stability_constraint

    def candidate(method):                 # None: the realistic stack's own compensation
        extra = "" if method is None else f'"actuator_compensation.method={method}", '
        f = _spec_with(tmp_path, "overrides = [",
                       'overrides = ["vehicle.rotors.tau_motor_s=0.06", ' + extra)
        spec = load_design_spec(f)
        return spec, candidate_config(spec, {"idapbc.N[0,0]": 0.03, "idapbc.k_d": 1.0}, None,
                                      nominal_config(spec))

    spec, cfg = candidate("none")
    assert spec.stability_stacks == ("ideal", "realistic")
    assert stability_constraint(cfg, "ideal", ("ideal",), 0.0) < 0.0       # stable there
    grows = slowest_decay_rate(with_stack(cfg, "realistic"))
    assert grows < 0.0                                                     # a growing mode
    assert stability_constraint(cfg, "ideal", spec.stability_stacks, 0.0) > 0.0
    spec, cfg = candidate(None)
    assert with_stack(cfg, "realistic").actuator_compensation.method == "rotor_speed_feedback"
    assert stability_constraint(cfg, "ideal", spec.stability_stacks, 0.0) < 0.0


HOVER_SPEC = """
name = "hp"
task = "hover_push"
base = "paper"
overrides = ["experiments.hover_push.duration_s=3"]
seed = 2
trials = 4
population = 2
scenarios = 2
holdout_scenarios = 2
risk = "mean"
verify_stacks = ["ideal"]

[[variable]]
key = "idapbc.N"
elements = [[0, 0], [1, 1]]
low = 0.004
high = 0.03
log = true

[[uncertainty]]
key = "vehicle.m"
relative = 0.05
"""


def test_a_hover_push_design_reads_the_experiments_own_metrics(tmp_path):
    """The hover-push task: its defaults (objectives, the built-in engine only), its metrics
    equal to the experiment's own case metrics of the same run, the inertia the push
    identifies close to the commanded one on the ideal stack (the paper's inertia shaping),
    and a study that writes its front and verifies against the experiment's big N."""
    from aphi.design.evaluate import _group_metrics
    from aphi.design.tasks import TASKS
    from aphi.experiments.hover_push.cases import case_metrics, scenario
    from aphi.sim.simulator import simulate

    f = tmp_path / "hp.toml"
    f.write_text(HOVER_SPEC)
    spec = load_design_spec(f)
    assert spec.objectives == ["identified_N_relative_error", "peak_pitch_rad"]
    assert spec.verify_engines == ["builtin"]
    cfg = candidate_config(spec, {"idapbc.N[0,0]": 0.01}, scenario_draws(spec)[0],
                           nominal_config(spec))
    (m,) = _group_metrics([cfg], "builtin", "hover_push")
    log = simulate(cfg, scenario(cfg))
    own = case_metrics(cfg, log)
    for k in TASKS["hover_push"].objectives:
        if k == "settling_time_s" and own[k] is None:      # not settled: a lower bound
            push_start = cfg.experiments.hover_push.push[0].start_s
            assert m[k] == float(log.t[-1]) - push_start and m[f"{k}_censored"] == 1.0
        else:
            assert m[k] == own[k] and f"{k}_censored" not in m, k
    assert m["identified_N_relative_error"] < 0.05
    # a study whose runs end 0.2 s after the push: no response settles in that time
    f.write_text(HOVER_SPEC.replace("duration_s=3", "duration_s=1.5").replace(
        'risk = "mean"', 'risk = "mean"\nobjectives = ["identified_N_relative_error", '
        '"settling_time_s"]'))
    spec = load_design_spec(f)
    res = run_design(spec, tmp_path / "out")
    assert res.front
    v = json.loads((tmp_path / "out" / "verification.json").read_text())
    assert [(c["engine"], c["stack"]) for c in v["cells"]] == [("builtin", "ideal")]
    assert v["cells"][0]["paper_big_N"]["objectives"].keys() == set(spec.objectives)
    cell, settle = v["cells"][0], v["claims"][2]
    assert cell["chosen"]["feasible"]
    # the settling times are bounds, and a comparison of bounds tests nothing, and says why
    assert cell["chosen"]["censored"]["settling_time_s"]
    assert cell["paper_big_N"]["censored"]["settling_time_s"]
    assert settle["verdict"] == "not tested" and "bound" in settle["why"]
    assert v["claims"][1]["verdict"] in ("holds", "does not hold")    # the inertia: tested


@pytest.mark.parametrize(("old", "new", "message"), [
    ('risk = "mean"', 'risk = "mean"\nverify_engines = ["mujoco"]', "cannot be flown"),
    ('risk = "mean"', 'risk = "mean"\nobjectives = ["contact_loss_fraction"]',
     "unknown objectives"),
    ('verify_stacks = ["ideal"]', 'verify_stacks = ["ideal"]\n[constraints]\n'
     'max_contact_loss_fraction = 0.1', "keeps no contact"),
    ('verify_stacks = ["ideal"]', 'verify_stacks = ["ideal"]\n[constraints]\n'
     'min_normal_force_p1_N = 0.1', "min_normal_force_p1_N: task 'hover_push' keeps no "
     "contact"),
    ("duration_s=3", "duration_s=0.5", "no push starts inside the run"),
    ('"experiments.hover_push.duration_s=3"', '"experiments.hover_push.duration_s=3", '
     "'experiments.hover_push.push=[{start_s=1.0, duration_s=0.005}]'",
     "identifying N needs at least"),
    ('"experiments.hover_push.duration_s=3"', '"experiments.hover_push.duration_s=3", '
     '"idapbc.schedule.mode=contact", "idapbc.schedule.N_contact=[0.02, 0.02, 0.0274]"',
     "schedule switches N"),
])
def test_bad_hover_push_specs_are_refused(tmp_path, old, new, message):
    f = tmp_path / "hp.toml"
    text = HOVER_SPEC.replace(old, new)
    assert text != HOVER_SPEC
    f.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_design_spec(f)


def test_a_study_on_a_local_dask_cluster_gives_the_same_trials(tmp_path):
    """The candidates' groups of runs as tasks of a local Dask cluster (two worker processes,
    127.0.0.1): the same trials, front and verification as the study run here."""
    f = _spec_with(tmp_path, 'verify_stacks = ["ideal", "realistic"]', 'verify_stacks = ["ideal"]')
    spec = load_design_spec(f)
    here = run_design(spec, tmp_path / "here")
    dask = run_design(spec, tmp_path / "dask", workers=2)
    assert _rows(tmp_path / "here" / "trials.parquet") == _rows(tmp_path / "dask" /
                                                                 "trials.parquet")
    assert here.front == dask.front and here.verification == dask.verification


def test_an_unreachable_scheduler_is_refused_before_the_folder_is_touched(spec_file, tmp_path):
    out = tmp_path / "out"
    res = runner.invoke(app, ["design", str(spec_file), "--out", str(out),
                              "--scheduler", "tcp://127.0.0.1:1"])
    assert res.exit_code == 2, res.output
    assert "cannot reach the Dask scheduler" in res.output
    assert not out.exists()
    res = runner.invoke(app, ["design", str(spec_file), "--out", str(out), "--workers", "2",
                              "--scheduler", "tcp://127.0.0.1:8786"])
    assert res.exit_code == 2 and "not both" in res.output


def test_a_push_that_barely_moves_the_pitch_identifies_nothing(tmp_path):
    """A push of zero force moves the pitch by the noise only, below the experiment's
    excitation threshold: its identification and settling are marked as no measurement
    (the experiment's own report does not judge them either)."""
    from aphi.design.evaluate import _group_metrics
    from aphi.experiments.hover_push.cases import MIN_PITCH_EXCITATION_RAD

    f = tmp_path / "hp.toml"
    f.write_text(HOVER_SPEC.replace('"experiments.hover_push.duration_s=3"',
                                    '"experiments.hover_push.duration_s=3", '
                                    "'experiments.hover_push.push=[{start_s=1.0}]'"))
    spec = load_design_spec(f)
    cfg = candidate_config(spec, {"idapbc.N[0,0]": 0.01}, None, nominal_config(spec))
    (m,) = _group_metrics([cfg], "builtin", "hover_push")
    assert m["diverged"] == 0.0 and m["peak_pitch_rad"] < MIN_PITCH_EXCITATION_RAD
    assert m["identified_N_relative_error_censored"] == m["settling_time_s_censored"] == 1.0


def test_a_stored_spec_without_the_entries_added_since_reads_as_now(tmp_path):
    """spec.json of a study an earlier aphi started lacks the entries added since (the
    stability constraint, the verification's engines and stacks, the task): read with their
    defaults it equals the same spec written now, so the study resumes; a stored spec that
    differs in a value still differs."""
    from aphi.design.spec import spec_as_now

    f = _spec_with(tmp_path, "[constraints]\nmin_decay_rate_per_s = 0.0\n", "")
    f.write_text(f.read_text().replace('verify_engines = ["builtin"]\n', ""))
    now = json.loads(load_design_spec(f).model_dump_json())
    old = json.loads(json.dumps(now))
    for key in ("verify_engines", "verify_stacks", "task"):
        old.pop(key)
    old["constraints"].pop("min_decay_rate_per_s")
    assert old != now and spec_as_now(old) == now
    old["seed"] = now["seed"] + 1
    assert spec_as_now(old) != now


def test_the_normal_force_margin_is_the_worst_scenarios_force_kept_over_99_percent(tmp_path):
    """``constraints.min_normal_force_p1_N``: the limit less the smallest over the scenarios
    of the force each run kept over 99 % of its slide; with no run measured (all diverged)
    it counts as no force."""
    from aphi.design.evaluate import _group_metrics, _summarize

    f = _spec_with(tmp_path, "min_decay_rate_per_s = 0.0", "min_normal_force_p1_N = 0.2")
    f.write_text(f.read_text().replace(      # a flat ceiling, which the paper's gains follow
        '"experiments.ceiling.slide_speed_mps=0.6"',
        '"experiments.ceiling.surface.dent_depth_m=0.0", '
        '"experiments.ceiling.surface.bulge_height_m=0.0"'))
    spec = load_design_spec(f)
    p = {"idapbc.N[0,0]": 0.014, "idapbc.k_d": 1.0}
    (ev,) = evaluate(spec, [p])
    runs = _group_metrics([candidate_config(spec, p, d) for d in scenario_draws(spec)],
                          "builtin")
    least = min(m["normal_force_p1_N"] for m in runs)
    assert least > 0.0                     # it kept contact: a force, not the floor
    assert ev.constraints["normal_force_p1_N"] == pytest.approx(0.2 - least, abs=1e-12)
    never = _summarize(spec, p, nominal_config(spec), [{"diverged": 1.0}], seed=0)
    assert never.constraints["normal_force_p1_N"] == 0.2


def test_a_non_finite_scenario_value_is_no_measurement(spec_file):
    """A scenario whose metric is NaN is left out of the risk measure (a NaN objective would
    make Optuna fail the trial) and marks the objective as unmeasured, so a verification
    comparison of it is "not tested"."""
    from aphi.design.evaluate import _summarize

    spec = load_design_spec(spec_file)
    ms = [{"diverged": 0.0, "normal_force_rmse_N": v, "contact_loss_fraction": 0.1}
          for v in (0.5, math.nan, 0.7)]
    ev = _summarize(spec, {}, nominal_config(spec), ms, seed=0)
    assert ev.objectives["normal_force_rmse_N"] == 0.6          # the mean of 0.5 and 0.7
    assert ev.censored == {"normal_force_rmse_N": True, "contact_loss_fraction": False}


def test_local_processes_give_the_runs_of_one_process(tmp_path):
    """A population evaluated on local worker processes of one loop thread each (the groups
    of runs as their tasks) gives every candidate's objectives, intervals, constraints and
    per-scenario values exactly as one process with its loop threads."""
    from aphi.design.evaluate import GROUP, LocalProcesses, evaluate

    spec = load_design_spec(_spec_with(tmp_path, "scenarios = 2\n", "scenarios = 3\n"))
    cands = [{v.name: v.low + f * (v.high - v.low) for v in spec.variable}
             for f in (0.2, 0.5, 0.8)]
    here = evaluate(spec, cands)
    pool = LocalProcesses(2)
    try:
        there = evaluate(spec, cands, client=pool)
    finally:
        pool.close()
    assert len(cands) * spec.scenarios <= 2 * GROUP
    for a, b in zip(here, there, strict=True):
        assert (a.objectives, a.intervals, a.constraints, a.per_scenario) == (
            b.objectives, b.intervals, b.constraints, b.per_scenario)


def test_local_processes_run_mujoco_as_one_process(tmp_path, monkeypatch):
    """MuJoCo runs handed to the local workers, one run per task, give the metrics of the
    same runs one after the other in this process."""
    pytest.importorskip("mujoco")
    from aphi.design.evaluate import LocalProcesses, evaluate

    spec = load_design_spec(_spec_with(tmp_path, "scenarios = 2\n", "scenarios = 3\n"))
    cands = [{v.name: 0.5 * (v.low + v.high) for v in spec.variable}]
    with monkeypatch.context() as m:
        m.setenv("NUMBA_NUM_THREADS", "1")          # one thread: the runs here, in turn
        here = evaluate(spec, cands, engine="mujoco")
    pool = LocalProcesses(2)
    try:
        there = evaluate(spec, cands, engine="mujoco", client=pool)
    finally:
        pool.close()
    assert here[0].per_scenario == there[0].per_scenario
    assert here[0].objectives == there[0].objectives


def test_local_workers_end_when_their_parent_is_killed(tmp_path):
    """A study killed outright (SIGKILL) leaves no worker behind: each local worker ends
    itself within seconds of its parent's end (a process pool's workers would wait for work
    forever)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(
        "import time\n"
        "if __name__ == '__main__':\n"
        "    from aphi.design.evaluate import LocalProcesses\n"
        "    pool = LocalProcesses(2)\n"
        "    [pool.submit(time.sleep, 0.5) for _ in range(4)]\n"
        "    time.sleep(2.0)\n"
        "    print(' '.join(str(p) for p in pool._pool._processes), flush=True)\n"
        "    time.sleep(120)\n")
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        workers = [int(p) for p in parent.stdout.readline().split()]
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
    assert len(workers) == 2

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        with open(f"/proc/{pid}/stat") as f:          # a zombie has ended
            return f.read().split(") ")[1][0] != "Z"

    deadline = time.monotonic() + 15.0
    while any(alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(p) for p in workers)
