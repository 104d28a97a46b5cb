"""The simulation's configuration: the control and physics rates (``[rates]``), the
scheduled external wrenches of a scenario and the tool-tip contact law (``[contact]``)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import (
    Field,
    model_validator,
)

from aphi.config.types import (
    FiniteFloat,
    NonNegFloat,
    PositiveFloat,
    StrictModel,
    Vector3,
)

__all__ = ["ContactConfig", "RatesConfig", "WrenchProfileConfig"]


class RatesConfig(StrictModel):
    """Rates (Hz). The physics rate must be an integer multiple of the control rate."""

    control_hz: PositiveFloat = 1000.0
    """Rate of the controller, tracker, observers and logs (Hz): the paper's 1 kHz."""
    physics_hz: PositiveFloat = 2000.0
    """Rate of the RK4 physics step (Hz); an integer multiple of ``control_hz``."""

    @model_validator(mode="after")
    def _ratio(self) -> RatesConfig:
        ratio = self.physics_hz / self.control_hz
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"physics_hz ({self.physics_hz}) must be an integer multiple of control_hz "
                f"({self.control_hz})"
            )
        return self

    @property
    def substeps(self) -> int:
        return round(self.physics_hz / self.control_hz)


class WrenchProfileConfig(StrictModel):
    """One scheduled external wrench, applied at a point of the body.

    ``profile``: ``step`` (on from ``start_s``), ``pulse`` (constant for ``duration_s``),
    ``half_sine`` (``sin(pi (t - start)/duration)`` for ``duration_s``), ``ramp`` (linear from 0
    to full over ``duration_s``, then held), ``table`` (piecewise-linear in ``table``: rows
    ``[t_s, fx, fy, fz, tx, ty, tz]`` in the world frame, ``start_s`` added to ``t_s``; the
    ``force_world_N`` and torque vectors are then not used).
    The force is in the world frame (N); ``torque_world_Nm`` is a pure torque in the world
    frame and ``torque_body_Nm`` one in the body frame (N m).
    ``point``: ``"tool_tip"``, ``"com"`` or 3 numbers (body frame, m, from the CoM).
    """

    profile: Literal["step", "pulse", "half_sine", "ramp", "table"] = "half_sine"
    """Shape in time: ``step``, ``pulse``, ``half_sine``, ``ramp`` or ``table`` (see above)."""
    start_s: NonNegFloat = 1.0
    """Start (s of simulated time)."""
    duration_s: NonNegFloat = 0.3
    """Duration of a ``pulse`` or ``half_sine``, rise time of a ``ramp`` (s)."""
    force_world_N: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Peak force, world frame (N)."""
    torque_world_Nm: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Peak pure torque, world frame (N m)."""
    torque_body_Nm: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Peak pure torque, body frame (N m)."""
    point: Literal["tool_tip", "com"] | Vector3 = "tool_tip"
    """Where the force acts: ``tool_tip``, ``com`` or 3 numbers (body frame, m, from the CoM)."""
    table: list[list[FiniteFloat]] | None = None
    """Rows ``[t_s, fx, fy, fz, tx, ty, tz]`` (world frame) of a ``table`` profile."""

    @model_validator(mode="after")
    def _check(self) -> WrenchProfileConfig:
        if self.profile in ("pulse", "half_sine", "ramp") and self.duration_s <= 0.0:
            raise ValueError(f"duration_s must be > 0 for a {self.profile} profile")
        if self.profile == "table":
            tab = np.asarray(self.table if self.table is not None else [], dtype=float)
            if tab.ndim != 2 or tab.shape[0] < 2 or tab.shape[1] != 7:
                raise ValueError("table needs at least 2 rows of [t_s, fx, fy, fz, tx, ty, tz]")
            if np.any(np.diff(tab[:, 0]) <= 0.0):
                raise ValueError("table times must be strictly increasing")
        elif self.table is not None:
            raise ValueError("table is only used with profile = 'table'")
        return self


class ContactConfig(StrictModel):
    """Tool-tip contact law (:mod:`aphi.sim.contact`): Hunt-Crossley normal force and
    regularized Coulomb friction. The default stiffness makes a 5 N press 0.1 mm deep."""

    stiffness_N_per_m: PositiveFloat = 5.0e4
    """Normal stiffness ``k`` of the surface (N/m)."""
    hunt_crossley_s_per_m: NonNegFloat = 10.0
    """``lambda`` of ``f_n = k delta (1 + lambda delta_dot)``: restitution about
    ``1 - (2/3) lambda v`` at impact speed ``v`` while ``lambda v`` is small (a first-order
    result; at ``lambda v`` near 1 the rebound is larger than it says)."""
    friction_mu: NonNegFloat = 0.2
    """Coulomb friction coefficient of the tool tip on the surface."""
    stiction_velocity_mps: PositiveFloat = 0.005
    """``v_eps`` of the regularized stick/slip law."""
    removed_at_s: NonNegFloat | None = None
    """The ceiling vanishes at this time (s): a sudden loss of contact (None: never)."""
    reference_normal_force_N: PositiveFloat = 2.0
    """Normal force at which MuJoCo's contact (linear damping, viscous stiction) is matched
    to this law's Hunt-Crossley damping ``k lambda delta`` and low-speed friction slope
    ``mu f_n / v_eps`` (:func:`aphi.sim.mujoco_backend.mujoco_contact_parameters`); the
    ceiling experiment's pressing force by default."""
    mujoco_stiction_velocity_mps: PositiveFloat = 0.05
    """Stiction velocity of MuJoCo's friction (viscous below the cone, slope
    ``mu f_ref / v``). Not ``stiction_velocity_mps``: a friction demand far beyond the cone
    at the sliding speed raises MuJoCo's normal force by the projection onto the elliptic
    cone (about ``mu`` times the excess) and lifts the tool off; with 5 mm/s the big-N slide
    lost contact 22 % of the time against 0 % (0.05 m/s and below: 0 %)."""
    mujoco_impedance: Annotated[float, Field(ge=1.0e-4, le=0.5, allow_inf_nan=False)] = 1.0e-3
    """MuJoCo ``solimp`` (constant impedance ``d``): its soft contact adds an inertance
    ``d / ((1 - d) A_hat)`` (kg) at the contact point to the spring-damper; small ``d``
    makes that mass negligible."""
    mujoco_noslip_iterations: Annotated[int, Field(ge=0, le=100)] = 10
    """Iterations of MuJoCo's no-slip solver (``opt.noslip_iterations``) after each step. Without
    it MuJoCo's soft friction is viscous below the cone with the slope of
    ``mujoco_stiction_velocity_mps``, ten times the built-in ``v_eps``: a sustained tangential
    force creeps the tip about ten times faster than the built-in regularized law does (the
    big-N tip crept about a centimetre through the ceiling's press). With it MuJoCo's stiction
    is effectively rigid, stickier than the built-in law; 0: off."""
    mujoco_damping: Literal["depth", "reference_depth"] = "depth"
    """How MuJoCo's contact damping is set: ``depth``, the Hunt-Crossley damping
    ``k lambda delta`` at the tip's current depth, written into the contact's ``solref``
    before every physics step (it grows from zero with the depth: MuJoCo's restitution then
    falls with the impact speed as this law's does); ``reference_depth``, one constant, that
    damping at the depth of ``reference_normal_force_N`` (the same restitution at every
    impact speed, where this law's falls with it: a bounce this law damps is sustained)."""
