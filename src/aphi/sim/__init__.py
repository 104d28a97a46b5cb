"""Simulation: scheduled wrenches, references, RK4 integrator, the compiled multi-rate loop."""

from aphi.sim.log import SimLog
from aphi.sim.simulator import (
    Scenario,
    SimulationError,
    build_params,
    simulate,
    simulate_batch,
    simulate_batches,
)

__all__ = ["Scenario", "SimLog", "SimulationError", "build_params", "simulate", "simulate_batch",
           "simulate_batches"]
