"""``aphi design``: robust, constrained, multi-objective gain synthesis for contact tasks.

A spec (:mod:`aphi.design.spec`) names the task, the decision variables (any config entry,
or elements of one), the objectives, the constraints and the uncertainty; the study
(:mod:`aphi.design.study`) searches with Optuna's NSGA-II, one generation as one batch of
the compiled loop (:mod:`aphi.design.evaluate`), and writes the Pareto front, the chosen
design and its verification on held-out scenarios.
"""

from aphi.design.evaluate import Evaluation, evaluate, risk
from aphi.design.load import load_design_spec
from aphi.design.spec import DesignSpec, candidate_config, scenario_draws
from aphi.design.study import DesignResult, pareto_front, run_design

__all__ = ["DesignResult", "DesignSpec", "Evaluation", "candidate_config", "evaluate",
           "load_design_spec", "pareto_front", "risk", "run_design", "scenario_draws"]
