"""Experiments of the paper, one module each; importing this package registers them."""

from aphi.experiments import (  # noqa: F401  (register themselves)
    ceiling,
    controllers,
    estimation,
    faults,
    hover_push,
    robustness,
    variable_impedance,
)
from aphi.experiments.registry import REGISTRY, Claim, ExperimentResult, register, run_experiment

__all__ = ["REGISTRY", "Claim", "ExperimentResult", "register", "run_experiment"]
