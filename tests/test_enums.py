"""The named codes of the compiled loop (statuses, wrench sources, saturation bits, F/T fault
kinds): each enum names exactly the options the configuration accepts, and the bits a run
logs decode through them to what happened in that run."""

from __future__ import annotations

import typing

import numpy as np

from aphi import load_config
from aphi.config import sensing as sensing_config
from aphi.config import types as config_types
from aphi.config.control import CONTROL_LAWS
from aphi.model.rotors import Saturation
from aphi.sensing.ft_health import FtFaultKind
from aphi.sim import Scenario, simulate
from aphi.sim.params import ControlLaw, Status, WrenchSource
from aphi.sim.simulator import STATUS_TEXT


def _literal(alias: object) -> set[str]:
    args = typing.get_args(alias)
    lit = args[0] if args and typing.get_origin(args[0]) is typing.Literal else alias
    return set(typing.get_args(lit))


def test_the_enums_name_the_configurations_options():
    assert {s.name.lower() for s in WrenchSource} == _literal(config_types.WrenchSource)
    assert {k.name.lower() for k in FtFaultKind} == _literal(sensing_config.FtFaultKind)
    assert [c.name.lower() for c in ControlLaw] == list(CONTROL_LAWS)
    # every failure status has its text; distinct bits
    assert set(STATUS_TEXT) == {int(s) for s in Status if s is not Status.OK}
    bits = [int(b) for b in Saturation]
    assert all(b & (b - 1) == 0 for b in bits) and len(set(bits)) == len(bits)


def test_a_logged_saturation_decodes_to_what_the_rotors_could_not_do():
    """Rotors that cannot lift the vehicle (top speed below hover): every step's thrust is
    clipped and the logged bits say THRUST; with the paper's rotors nothing is clipped in
    hover."""
    weak = load_config("paper", ["vehicle.rotors.enabled=true",
                                 "vehicle.rotors.omega_max_radps=500"])
    log = simulate(weak, Scenario.hover(weak, 0.2))
    flags = [Saturation(int(v)) for v in log["saturation"]]
    assert all(Saturation.THRUST in f for f in flags[1:])
    ok = load_config("paper", ["vehicle.rotors.enabled=true"])
    log = simulate(ok, Scenario.hover(ok, 0.2))
    assert not np.any(log["saturation"][5:])
