"""The seam for a controller beside IDA-PBC: what a control law declares so that the loop can
fly it.

IDA-PBC (:mod:`aphi.control.idapbc`) is the loop's base law: its input is computed at every
step for every vehicle (its thrust, its components in the log, the pre-compensation). Another
law replaces part of that input (INDI: the attitude torque) and is three files:

1. ``aphi/config/control.py``: its name in ``ControlLawName`` and its settings' section on
   :class:`~aphi.config.control.ControlConfig` (a field named like the law), with a
   ``check_fits(cfg)`` method that refuses a configuration it cannot fly, naming the field.
2. ``aphi/control/<name>.py``: its parameter record (a ``NamedTuple``), the record's builder
   from the configuration, its kernels, and ``LAW``, a :class:`LawSpec` naming them.
3. ``aphi/sim/laws/<name>.py``: its stage, ``<name>_input(V, st, k, sc) -> bool``, which
   reads the vehicle's records (its own as ``V.laws.<name>``, its state as ``st.law``) and
   writes the plant input ``st.u`` (False if not finite).

``python -m aphi._codegen`` then writes the enum of the laws, the record of their parameters
and the one branch on ``control.law`` (:mod:`aphi.sim.law_table`,
:mod:`aphi.sim.law_dispatch`) from these declarations; a test fails when they are stale.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["LawSpec"]


@dataclass(frozen=True)
class LawSpec:
    """What a control law other than IDA-PBC declares (``LAW`` in its control module).

    Parameters
    ----------
    name : str
        Its name in ``control.law`` (lower case; the module names are ``aphi.control.<name>``
        and ``aphi.sim.laws.<name>``).
    record : type
        Its parameter record, a ``NamedTuple`` of floats, ints and arrays (one vehicle).
    build : callable
        ``build(cfg) -> record``: the record of one validated
        :class:`~aphi.config.models.AphiConfig` (built for every vehicle, whichever law it
        flies, so that a batch may mix laws).
    state_width : int
        Slots of its state in ``SimState.law`` (zero at the start; the loop's stability check
        perturbs them, so its modes are seen).
    summary : str
        One line: what it computes (the enum member's docstring).
    reads_motor_model : bool
        With the rotor model and no lag compensation, the loop advances the controller's motor
        model (``SimState.omega_hat``) under the commands for it (INDI's delivered torque).
    """

    name: str
    record: type
    build: Callable[[Any], Any]
    state_width: int
    summary: str
    reads_motor_model: bool = False

    def __post_init__(self) -> None:
        if not self.name.isidentifier() or self.name != self.name.lower():
            raise ValueError(f"a law's name must be a lower-case identifier, not {self.name!r}")
        if not hasattr(self.record, "_fields"):
            raise TypeError(f"law {self.name!r}: its record must be a NamedTuple")
        if self.state_width < 0:
            raise ValueError(f"law {self.name!r}: state_width must be >= 0")
        module = sys.modules.get(getattr(self.build, "__module__", ""))
        if getattr(module, getattr(self.build, "__name__", ""), None) is not self.build:
            raise TypeError(f"law {self.name!r}: build must be a function defined at the top "
                            "level of a module (the generated table imports it by name)")
