"""The controller seam (:mod:`aphi.control.laws`): the generated law modules are current, a
law is found from its three files and refused when one is missing, a toy law goes through the
documented path (its enum member, its record, its state width, its branch), and a batch that
mixes laws flies each vehicle exactly as it flies alone."""

from __future__ import annotations

import importlib
import sys
from typing import NamedTuple

import numpy as np
import pytest

from aphi import _codegen, load_config
from aphi.config import with_stack
from aphi.config.control import CONTROL_LAWS
from aphi.control.laws import LawSpec
from aphi.experiments.controllers import with_law
from aphi.experiments.hover_push import scenario
from aphi.sim.law_table import LAW_WIDTH, ControlLaw, Laws
from aphi.sim.params import SimState
from aphi.sim.simulator import simulate_batch


def test_the_generated_law_modules_are_current():
    specs = _codegen.law_specs()
    assert [s.name for s in specs] == list(CONTROL_LAWS[1:])
    assert _codegen.LAW_TABLE.read_text() == _codegen.render_law_table(specs)
    assert _codegen.LAW_DISPATCH.read_text() == _codegen.render_law_dispatch(specs)
    assert [c.name.lower() for c in ControlLaw] == list(CONTROL_LAWS)
    assert list(Laws._fields) == list(CONTROL_LAWS[1:])
    assert max(s.state_width for s in specs) == LAW_WIDTH
    assert SimState.__annotations__["law"] is not None


def test_a_law_without_its_declaration_or_its_stage_is_refused(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="idapbc"):
        _codegen.law_specs(["indi"])
    with pytest.raises(TypeError, match=r"aphi.control.tracker must define LAW"):
        _codegen.law_specs(["idapbc", "tracker"])           # a module without LAW
    monkeypatch.setattr(_codegen, "LAWS_DIR", tmp_path)      # INDI's stage module missing
    with pytest.raises(TypeError, match=r"no stage module aphi.sim.laws.indi"):
        _codegen.law_specs()


def test_a_spec_checks_what_it_declares():
    class Rec(NamedTuple):
        gain: float

    with pytest.raises(ValueError, match="lower-case"):
        LawSpec("Toy", Rec, lambda cfg: Rec(1.0), 1, "x")
    with pytest.raises(TypeError, match="NamedTuple"):
        LawSpec("toy", dict, lambda cfg: {}, 1, "x")
    with pytest.raises(ValueError, match="state_width"):
        LawSpec("toy", Rec, lambda cfg: Rec(1.0), -1, "x")
    with pytest.raises(TypeError, match="top level"):      # the table imports it by name
        LawSpec("toy", Rec, lambda cfg: Rec(1.0), 1, "x")


TOY_MODULE = '''
from typing import NamedTuple


class Toy(NamedTuple):
    gain: float


def toy_record(cfg):
    return Toy(2.0 * cfg.vehicle.m)
'''


def test_a_toy_law_goes_through_the_documented_path(tmp_path, monkeypatch):
    """A third law declared as CONTRIBUTING says: the generated table gives it the next enum
    value, its record in ``Laws`` (built from the configuration), the wider state, and the
    dispatch one branch to its stage; the motor model is advanced for the laws that ask."""
    (tmp_path / "toy_law_record.py").write_text(TOY_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("toy_law_record")
    toy = LawSpec("toy", mod.Toy, mod.toy_record, 40, "A toy law.", reads_motor_model=True)
    specs = [*_codegen.law_specs(), toy]
    (tmp_path / "toy_law_table.py").write_text(_codegen.render_law_table(specs))
    table = importlib.import_module("toy_law_table")
    try:
        assert [(c.name, int(c)) for c in table.ControlLaw] == [
            ("IDAPBC", 0), ("INDI", 1), ("TOY", 2)]
        assert table.LAW_TOY == 2 and table.CONTROL_LAWS["toy"] == 2
        assert table.LAW_WIDTH == 40
        cfg = load_config("paper")
        laws = table.law_records(cfg)
        assert laws.toy == mod.Toy(2.0 * cfg.vehicle.m)
        assert type(laws.indi).__name__ == "Indi"
        text = _codegen.render_law_dispatch(specs)
        assert "from aphi.sim.laws.toy import toy_input" in text
        assert "    if law == 2:\n        return toy_input(V, st, k, sc)" in text
        assert "return law == 1 or law == 2" in text
        compile(text, "law_dispatch.py", "exec")
    finally:
        sys.modules.pop("toy_law_table", None)
        sys.modules.pop("toy_law_record", None)


@pytest.mark.parametrize("stack", ["ideal", "realistic"])
def test_a_batch_that_mixes_laws_flies_each_vehicle_as_alone(stack):
    """IDA-PBC and INDI side by side in one batch: each vehicle's log is bitwise the log of
    the same vehicle flown alone (the law is per vehicle; nothing of one leaks to the other),
    and the two laws differ (the branch is taken)."""
    base = with_stack(load_config("paper"), stack)
    cfgs = [base, with_law(base, "indi")]
    assert (cfgs[0].control.law, cfgs[1].control.law) == ("idapbc", "indi")
    scens = [scenario(c) for c in cfgs]
    together = simulate_batch(cfgs, scens)
    for c, s, log in zip(cfgs, scens, together, strict=True):
        (alone,) = simulate_batch([c], [s])
        assert alone.status == log.status == "ok"
        np.testing.assert_array_equal(alone.data, log.data)
    assert not np.array_equal(together[0]["u"], together[1]["u"])
