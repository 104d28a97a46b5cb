"""The tasks a design is made for. Each flies one experiment's scenario and names what a
design may minimize there, the engines that can fly it and the reference the verification
compares the chosen design with (that experiment's big-``N`` case, the paper's gains).

* ``ceiling``: the ceiling slide of the ceiling experiment (press, slide along the uneven
  ceiling, settle); a run whose tool never touched the ceiling has contact loss 1 and a
  normal force of 0, whose RMS error from the pressing force ``F`` is ``F``, and counts as
  diverged.
* ``hover_push``: the hover-push experiment (hover, the pushes of
  ``experiments.hover_push.push`` on the tool tip, settle): how faithfully the loop realizes
  the commanded apparent inertia (the inertia identified from the response, as the
  experiment identifies it) and how it rides out the push. The built-in physics only (the
  experiment's requirement).

A task is one subclass of :class:`Task` and its entry in :data:`TASKS`.
"""

from __future__ import annotations

import math
from typing import ClassVar

from aphi.config.loader import ConfigError
from aphi.config.models import AphiConfig
from aphi.experiments.settings import ExperimentSettings
from aphi.sim.log import SimLog
from aphi.sim.scenario import Scenario

__all__ = ["TASKS", "CeilingTask", "HoverPushTask", "Task"]

Metrics = dict[str, float | None]


class Task:
    """What a design task supplies (class attributes and methods; no state)."""

    name: ClassVar[str]
    objectives: ClassVar[dict[str, str]]
    """Each metric a design may minimize on this task, and what it is."""
    default_objectives: ClassVar[tuple[str, ...]]
    engines: ClassVar[tuple[str, ...]]
    """The physics engines that can fly it (the verification's default)."""
    contact: ClassVar[bool]
    """Whether it keeps a contact (``constraints.max_contact_loss_fraction`` applies)."""

    @property
    def settings(self) -> ExperimentSettings:
        """The experiment's model settings the candidates fly with."""
        raise NotImplementedError

    def scenario(self, cfg: AphiConfig) -> Scenario:
        """The flight of one run of ``cfg``.

        Parameters
        ----------
        cfg : AphiConfig
            One run's configuration.
        """
        raise NotImplementedError

    def metrics(self, cfg: AphiConfig, log: SimLog | None) -> Metrics:
        """The metrics one run gives the design: ``diverged`` (1 or 0) and, for a run that
        did not diverge, every objective (None: not measured) and
        ``rotor_saturation_fraction`` with the rotor model.

        Parameters
        ----------
        cfg : AphiConfig
            The run's configuration.
        log : SimLog or None
            Its log (None, or a status other than ``ok``: it diverged).
        """
        raise NotImplementedError

    def reference(self, nominal: AphiConfig) -> AphiConfig:
        """The design the verification compares with: the experiment's big-``N`` case.

        Parameters
        ----------
        nominal : AphiConfig
            The candidates' nominal configuration.
        """
        raise NotImplementedError

    def check(self, nominal: AphiConfig) -> None:
        """ConfigError when the task cannot measure its objectives on ``nominal`` (checked
        when a spec loads).

        Parameters
        ----------
        nominal : AphiConfig
            The candidates' nominal configuration.
        """


class CeilingTask(Task):
    """The ceiling slide (see the module docstring)."""

    name = "ceiling"
    objectives: ClassVar[dict[str, str]] = {
        "normal_force_rmse_N": "RMS error of the normal force from the pressing force over "
                               "the slide (N)",
        "contact_loss_fraction": "fraction of the slide without contact",
        "normal_force_std_N": "standard deviation of the normal force over the slide (N)",
        "slide_lateral_excursion_m": "largest sideways distance of the tool tip from its "
                                     "reference over the slide (m)",
        "press_tip_drift_m": "largest horizontal drift of the tool tip during the static "
                             "press (m)",
    }
    default_objectives = ("normal_force_rmse_N", "contact_loss_fraction")
    engines = ("builtin", "mujoco")
    contact = True

    @property
    def settings(self) -> ExperimentSettings:
        from aphi.experiments.ceiling.scenario import SETTINGS

        return SETTINGS

    def scenario(self, cfg: AphiConfig) -> Scenario:
        from aphi.experiments.ceiling.scenario import ceiling_scenario

        return ceiling_scenario(cfg)

    def metrics(self, cfg: AphiConfig, log: SimLog | None) -> Metrics:
        from aphi.experiments.ceiling.scenario import ceiling_metrics

        if log is None or log.status != "ok":
            return {"diverged": 1.0}
        m = ceiling_metrics(cfg, log)
        F = float(cfg.experiments.ceiling.press_force_N)
        out: Metrics = {"diverged": 0.0}
        if m.get("contact_loss_fraction") is None:        # never touched
            out.update(diverged=1.0, contact_loss_fraction=1.0, normal_force_rmse_N=F,
                       normal_force_std_N=0.0, normal_force_p1_N=0.0)
        else:
            mean, std = float(m["normal_force_mean_N"]), float(m["normal_force_std_N"])
            # mean((f - F)^2) = var(f) + (mean(f) - F)^2 over the same samples
            out.update(contact_loss_fraction=float(m["contact_loss_fraction"]),
                       normal_force_rmse_N=math.sqrt(std ** 2 + (mean - F) ** 2),
                       normal_force_std_N=std,
                       normal_force_p1_N=float(m["normal_force_p1_N"]))
        for k in ("slide_lateral_excursion_m", "press_tip_drift_m",
                  "rotor_saturation_fraction"):
            v = m.get(k)
            out[k] = None if v is None else float(v)
        return out

    def reference(self, nominal: AphiConfig) -> AphiConfig:
        from aphi.experiments.ceiling.scenario import case_configs

        return case_configs(nominal)["big"]


class HoverPushTask(Task):
    """Hover-push (see the module docstring). A response that has not settled back into the
    experiment's band by the end of the run (the band is a fraction of the peak: the state
    noise can keep the pitch outside it) counts with the time from the push to the end, a
    lower bound of its settling time, and is marked censored: the search ranks it last, the
    verification calls a comparison of it "not tested". So are the identification and the
    settling of a run whose push moved the pitch less than the experiment's
    ``MIN_PITCH_EXCITATION_RAD`` (nothing to identify from; the experiment does not judge
    them either). Roll's identification is not an objective: that excitation check is on
    pitch only."""

    name = "hover_push"
    objectives: ClassVar[dict[str, str]] = {
        "identified_N_relative_error": "relative error of the pitch inertia identified from "
                                       "the push's response from the commanded N_yy",
        "settling_time_s": "time from the push until the pitch stays in the experiment's "
                           "settle band (s)",
        "peak_pitch_rad": "largest pitch excursion after the push (rad)",
        "max_position_error_m": "largest distance from the hover point over the run (m)",
    }
    default_objectives = ("identified_N_relative_error", "peak_pitch_rad")
    engines = ("builtin",)
    contact = False

    @property
    def settings(self) -> ExperimentSettings:
        from aphi.experiments.hover_push.cases import SETTINGS

        return SETTINGS

    def scenario(self, cfg: AphiConfig) -> Scenario:
        from aphi.experiments.hover_push.cases import scenario

        return scenario(cfg)

    def metrics(self, cfg: AphiConfig, log: SimLog | None) -> Metrics:
        from aphi.experiments.hover_push.cases import (
            MIN_PITCH_EXCITATION_RAD,
            case_metrics,
            push_window,
        )

        if log is None or log.status != "ok":
            return {"diverged": 1.0}
        m = case_metrics(cfg, log)
        window = push_window(cfg)
        out: Metrics = {"diverged": 0.0}
        for k in self.objectives:
            v = m.get(k)
            out[k] = None if v is None else float(v)
        if out["settling_time_s"] is None and window is not None:
            out["settling_time_s"] = float(log.t[-1]) - window[0]
            out["settling_time_s_censored"] = 1.0
        peak = out["peak_pitch_rad"]
        if peak is not None and peak < MIN_PITCH_EXCITATION_RAD:
            for k in ("identified_N_relative_error", "settling_time_s"):
                out[f"{k}_censored"] = 1.0
        v = m.get("rotor_saturation_fraction")
        out["rotor_saturation_fraction"] = None if v is None else float(v)
        return out

    def reference(self, nominal: AphiConfig) -> AphiConfig:
        from aphi.experiments.hover_push.cases import case_configs

        return case_configs(nominal)["big"]

    def check(self, nominal: AphiConfig) -> None:
        from aphi.experiments.hover_push.cases import MIN_PUSH_SAMPLES, NO_PUSH, push_window

        window = push_window(nominal)
        if window is None:
            raise ConfigError(f"task = \"hover_push\": {NO_PUSH}")
        n = (window[1] - window[0]) * nominal.rates.control_hz
        if n < MIN_PUSH_SAMPLES:
            raise ConfigError(f"task = \"hover_push\": experiments.hover_push.push lasts "
                              f"{n:.3g} control periods; identifying N needs at least "
                              f"{MIN_PUSH_SAMPLES}")
        if nominal.idapbc.schedule.mode != "fixed":
            raise ConfigError("task = \"hover_push\": idapbc.schedule switches N during the "
                              "run; the commanded N it identifies against must be fixed")


TASKS: dict[str, Task] = {t.name: t for t in (CeilingTask(), HoverPushTask())}
"""Every design task by its name (the spec's ``task``)."""
