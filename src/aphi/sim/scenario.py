"""What a run does (:class:`Scenario`): a reference, scheduled wrenches, a duration, an initial
state and, for the tool-tip contact, a ceiling profile."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from aphi.config.models import AphiConfig, WrenchProfileConfig
from aphi.sim.reference import hover_reference


@dataclass
class Scenario:
    """What a run does: a reference, scheduled wrenches, a duration and an initial state.

    Parameters
    ----------
    reference : ndarray
        Waypoints ``(n, 4)``: ``[t_s, x, y, z]`` world NED (m), or ``(n, 5)`` with a pressing
        force (N, upward) as the last column.
    duration_s : float
        Length of the run (s).
    wrenches : sequence of WrenchProfileConfig
        Scheduled external wrenches (pushes; at the CoM or the tool tip).
    x0 : ndarray or None
        Initial plant state (12,); None: at rest at the first waypoint, level, yaw psi*.
    ceiling : ndarray or None
        Ceiling profile ``(n, 2)`` ``[x, z_c]`` for tool-tip contact (None: no contact).
    log_every : int
        Log one control step in this many (sweeps log at a lower rate to save memory).
    sensing : {"auto", "all"}
        ``auto``: run only what the configured wrench source needs; ``all``: also run the F/T
        sensor and both observers (to compare them), whatever feeds the controller.
    """

    reference: np.ndarray
    duration_s: float
    wrenches: Sequence[WrenchProfileConfig] = field(default_factory=list)
    x0: np.ndarray | None = None
    ceiling: np.ndarray | None = None
    log_every: int = 1
    sensing: Literal["auto", "all"] = "auto"

    @classmethod
    def hover(
        cls, cfg: AphiConfig, duration_s: float, position_world_m: np.ndarray | None = None,
        wrenches: Sequence[WrenchProfileConfig] = (),
    ) -> Scenario:
        """Hold a position for ``duration_s`` (a constant reference), with ``wrenches``.

        Parameters
        ----------
        cfg : AphiConfig
            The configuration (its hover-push experiment's position is the default).
        duration_s : float
            Length of the run (s).
        position_world_m : ndarray or None
            Where to hover (3, NED world, m); None:
            ``experiments.hover_push.hover_position_world_m``.
        wrenches : sequence of WrenchProfileConfig
            Scheduled external wrenches.
        """
        pos = (cfg.experiments.hover_push.hover_position_world_m
               if position_world_m is None else position_world_m)
        return cls(hover_reference(pos), duration_s, list(wrenches))

    def __post_init__(self) -> None:
        from aphi._validation import as_finite, real_array

        ref = real_array("Scenario.reference", self.reference, "a table of real numbers"
                         ).astype(float)
        if ref.ndim != 2 or ref.shape[1] not in (4, 5) or ref.shape[0] < 1:
            raise ValueError("Scenario.reference must have shape (n, 4) [t_s, x, y, z] or "
                             "(n, 5) [t_s, x, y, z, f_press_N]")
        if ref.shape[1] == 4:
            ref = np.column_stack([ref, np.zeros(len(ref))])
        if not np.all(np.isfinite(ref)):
            raise ValueError("Scenario.reference contains a non-finite number")
        if np.any(np.diff(ref[:, 0]) <= 0):
            raise ValueError("Scenario.reference times must be strictly increasing")
        duration = as_finite("Scenario.duration_s", self.duration_s)
        if not duration > 0:
            raise ValueError(f"Scenario.duration_s must be > 0, got {self.duration_s}")
        self.duration_s = duration
        self.reference = ref
        if (isinstance(self.log_every, bool) or not isinstance(self.log_every, int | np.integer)
                or int(self.log_every) < 1):
            raise ValueError(f"Scenario.log_every must be an integer >= 1, got "
                             f"{self.log_every!r}")
        if self.ceiling is not None:
            c = real_array("Scenario.ceiling", self.ceiling, "a table of real numbers"
                           ).astype(float)
            if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 2 or not np.all(np.isfinite(c)):
                raise ValueError("Scenario.ceiling must be a finite (n >= 2, 2) table [x, z_c]")
            if np.any(np.diff(c[:, 0]) <= 0):
                raise ValueError("Scenario.ceiling: x must be strictly increasing (the ceiling "
                                 "must be a function of the horizontal position)")
            self.ceiling = c
        if self.x0 is not None:
            x0 = real_array("Scenario.x0", self.x0, "12 real numbers").astype(float)
            if x0.shape != (12,) or not np.all(np.isfinite(x0)):
                raise ValueError("Scenario.x0 must be 12 finite numbers [p, v, eta, omega]")
            self.x0 = x0


def initial_state(cfg: AphiConfig, scenario: Scenario) -> np.ndarray:
    """Plant state at t = 0 (12,)."""
    if scenario.x0 is not None:
        return np.asarray(scenario.x0, dtype=float)
    x0 = np.zeros(12)
    x0[:3] = scenario.reference[0, 1:4]
    x0[8] = cfg.tracker.psi_star_rad
    return x0


def n_steps(cfg: AphiConfig, scenario: Scenario) -> int:
    return round(scenario.duration_s * cfg.rates.control_hz) + 1
