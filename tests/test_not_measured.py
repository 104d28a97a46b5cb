"""A metric that was not measured is null with the reason, and a claim that was not tested
is "not tested", never "holds": experiments with nothing to measure say so."""

import json

import numpy as np

from aphi import load_config
from aphi.experiments import ceiling
from aphi.experiments.registry import claims_summary, run_experiment
from aphi.sim import Scenario, simulate

SHORT = ["experiments.hover_push.duration_s=2.0", "experiments.hover_push.damping_scan=[1.0]"]


def _claims(out):
    return json.loads((out / "metrics.json").read_text())


def test_hover_push_without_a_push_measures_nothing(tmp_path):
    for push in ("[]", "[{profile='half_sine', start_s=5.0, duration_s=0.3, "
                       "force_world_N=[0, 0, 3.0]}]"):                   # after the end
        out = tmp_path / f"hp{len(push)}"
        res = run_experiment("hover-push", load_config(
            "paper", [*SHORT, f"experiments.hover_push.push={push}"]), out)
        assert [c.status for c in res.claims] == ["not tested"] * 3
        assert claims_summary(res.claims) == "no claim tested"
        data = _claims(out)
        for case in ("small", "big"):
            m = data["metrics"][case]
            for key in ("settling_time_s", "identified_N", "peak_pitch_rad"):
                assert m[key] is None and "no push" in m["not_measured"][key]
            assert m["max_position_error_m"] is not None            # this one is measured
        assert data["metrics"]["damping_scan"] is None
        assert all(c["status"] == "not tested" and c["holds"] is None
                   for c in data["claims"])


def test_a_push_cut_short_by_the_end_of_the_run_is_noted(tmp_path):
    res = run_experiment("hover-push", load_config("paper", [
        *SHORT, "experiments.hover_push.push=[{profile='pulse', start_s=1.5, duration_s=1.0, "
        "force_world_N=[0, 0, 2.0]}]"]), tmp_path / "hp")
    assert any("after the end of the run" in n for n in res.notes)


def test_a_slide_that_never_touches_measures_no_contact():
    cfg = load_config("paper")
    c = ceiling.case_configs(cfg)["small"]
    log = simulate(c, Scenario.hover(c, 2.0))          # no ceiling: the tool never touches
    m = ceiling.ceiling_metrics(c, log)
    for key in ceiling.CONTACT_METRICS:
        assert m[key] is None and "never touched" in m["not_measured"][key]
    claim = ceiling._contact_claim("s", "p", m, m, "builtin")
    assert claim.holds is None and claim.measured.startswith("not tested")


def test_estimation_without_a_mass_error_does_not_test_the_offset_claim(tmp_path):
    res = run_experiment("estimation", load_config("paper", [
        "sensing.observer.mass_error=0.0"]), tmp_path / "e")
    offset = next(c for c in res.claims if "mass" in c.statement)
    assert offset.holds is None and "no mass error" in offset.measured
    assert any("your setting" in n for n in res.notes)          # the user's 0 was used
    assert np.isfinite(res.metrics["biased"]["observer"]["f_z"]["rmse"])
