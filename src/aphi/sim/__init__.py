"""Simulation: scheduled wrenches, references, RK4 integrator, the compiled multi-rate loop.

The names below are imported on first use (PEP 562), so that importing one module of the
package (the records of :mod:`aphi.sim.params`, which ``python -m aphi._codegen`` reads to
write the loop's generated modules) does not import the compiled loop, which imports those
generated modules."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from aphi.sim.log import SimLog
    from aphi.sim.simulator import (
        Scenario,
        SimulationError,
        build_params,
        simulate,
        simulate_batch,
        simulate_batches,
        simulate_reduced,
    )

__all__ = ["Scenario", "SimLog", "SimulationError", "build_params", "simulate", "simulate_batch",
           "simulate_batches", "simulate_reduced"]

_HOME = {"SimLog": "aphi.sim.log", **dict.fromkeys(
    ["Scenario", "SimulationError", "build_params", "simulate", "simulate_batch",
     "simulate_batches", "simulate_reduced"], "aphi.sim.simulator")}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        value = getattr(importlib.import_module(_HOME[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'aphi.sim' has no attribute {name!r}")
