"""The controllers' configuration: which controller flies the vehicle (``[control]``) and the
settings of the second one (INDI), IDA-PBC's gains and target impedance (``[idapbc]``, with
the variable-impedance schedule and the energy tank), the position tracker (``[tracker]``)
and the compensation of the motor lag (``[actuator_compensation]``).

Both controllers are given one target, the impedance of ``[idapbc]`` (the paper's names):
apparent rotational inertia ``N``, stiffness ``K_p``, damping ``K_bar_R`` about the tracker's
attitude set point, apparent mass ``m_d`` and damping ``k_bar_T`` along the thrust axis,

    N eta_dd + K_bar_R eta_d + K_p (eta - eta*) = tau_ext.

IDA-PBC (the paper, :mod:`aphi.control.idapbc`) reaches it by energy shaping, damping
injection and the measured wrench; INDI (:mod:`aphi.control.indi`) by inverting the attitude
dynamics incrementally about the measured angular acceleration and the torque the rotors
deliver.
"""

from __future__ import annotations

import math
import warnings
from typing import Annotated, Any, Literal, get_args

import numpy as np
from pydantic import (
    Field,
    field_validator,
    model_validator,
)

from aphi.config.types import (
    FiniteFloat,
    Matrix3,
    NonNegFloat,
    PositiveFloat,
    SpdMatrix3,
    StrictModel,
    Vector3,
    nonnegative_vector,
)

__all__ = [
    "COMPENSATION_METHODS",
    "CONTROL_LAWS",
    "ActuatorCompensationConfig",
    "CompensationMethod",
    "ControlConfig",
    "ControlLawName",
    "EnergyTankConfig",
    "IdaPbcConfig",
    "ImpedanceScheduleConfig",
    "IndiConfig",
    "Remark1Warning",
    "TrackerConfig",
    "remark1_margin",
]


ControlLawName = Literal["idapbc", "indi"]
CONTROL_LAWS: tuple[ControlLawName, ...] = get_args(ControlLawName)
"""The names ``control.law`` accepts, the base law IDA-PBC first; each other one has its
settings' section here (``ControlConfig.<name>``) and its modules ``aphi.control.<name>`` and
``aphi.sim.laws.<name>`` (:mod:`aphi.control.laws`)."""


class IndiConfig(StrictModel):
    """Incremental nonlinear dynamic inversion of the attitude (:mod:`aphi.control.indi`):
    ``tau = tau_f + J (omega_dot_des - omega_dot_f)``, with ``omega_dot_f`` the derivative of
    the filtered body rate and ``tau_f`` the torque the rotors deliver through the same
    filter (the two are synchronized), ``omega_dot_des`` the target impedance's angular
    acceleration. The thrust is IDA-PBC's (its translational impedance, ``m_d`` and
    ``k_bar_T``)."""

    filter_cutoff_hz: PositiveFloat = 30.0
    """Cut-off of the second-order low-pass (damping ratio ``filter_damping``) on the body rate
    and, identically, on the delivered torque (Hz). Must lie below the control rate's Nyquist
    frequency."""
    filter_damping: PositiveFloat = 0.7071067811865476
    """Damping ratio of that low-pass (``1/sqrt(2)``: Butterworth)."""
    rotor_speed_source: Literal["model", "telemetry"] = "model"
    """With the rotor model on, where the delivered torque ``A Omega^2`` takes its rotor speeds
    from: the controller's first-order motor model driven by its own commands (the motor
    constants of ``actuator_compensation``) or the ESC telemetry
    (``vehicle.rotors.telemetry`` must be enabled). Without the rotor model the delivered
    torque is the command held over the last period (ideal actuators)."""

    def check_fits(self, cfg: Any) -> None:
        """Raise ValueError unless INDI can fly the configuration ``cfg`` (an
        :class:`~aphi.config.models.AphiConfig`), naming the field: INDI has no energy tank,
        variable impedance, motor-lag compensation or rotor-effectiveness estimation (each is
        built on IDA-PBC's energy or its input), and its filter must lie below the control
        rate's Nyquist frequency."""
        rot = cfg.vehicle.rotors
        law = "with control.law = 'indi'"
        if cfg.idapbc.schedule.mode != "fixed":
            raise ValueError(f"idapbc.schedule.mode must be 'fixed' {law}: the variable "
                             "impedance switches IDA-PBC's gains and meters IDA-PBC's energy")
        if cfg.idapbc.tank.enabled:
            raise ValueError(f"idapbc.tank.enabled must be false {law}: the tank pays for "
                             "IDA-PBC's energy shaping")
        if cfg.actuator_compensation.method != "none":
            raise ValueError(f"actuator_compensation.method must be 'none' {law}: INDI feeds "
                             "the delivered torque back itself (control.indi."
                             "rotor_speed_source)")
        if cfg.actuator_compensation.effectiveness_estimation:
            raise ValueError("actuator_compensation.effectiveness_estimation must be false "
                             f"{law}: it separates the observer's residual from IDA-PBC's "
                             "input")
        if rot.enabled and self.rotor_speed_source == "telemetry" and not rot.telemetry.enabled:
            raise ValueError("control.indi.rotor_speed_source = 'telemetry' needs "
                             "vehicle.rotors.telemetry.enabled = true")
        nyq = 0.5 * cfg.rates.control_hz
        if self.filter_cutoff_hz >= nyq:
            raise ValueError(f"control.indi.filter_cutoff_hz ({self.filter_cutoff_hz:g}) must "
                             f"be below the control rate's Nyquist frequency ({nyq:g} Hz)")


class ControlConfig(StrictModel):
    """The controller of the loop, chosen here and nowhere else."""

    law: ControlLawName = "idapbc"
    """``idapbc``: the paper's IDA-PBC (29) with the pre-compensation (8). ``indi``: the
    attitude by incremental nonlinear dynamic inversion toward the same target impedance; no
    energy tank, variable impedance or motor-lag compensation (those are IDA-PBC's)."""
    indi: IndiConfig = Field(default_factory=IndiConfig)
    """INDI's own settings (used with ``law = "indi"``)."""


class Remark1Warning(UserWarning):
    """Remark 1 of the paper does not hold: ``K_R = N^-1 (K_bar_R - k_d N) N^-1`` is not PD."""


class ImpedanceScheduleConfig(StrictModel):
    """Variable impedance (:mod:`aphi.control.impedance`): ``N`` and ``K_bar_R`` blended from
    the free-flight gains of ``idapbc`` to contact gains when contact is detected from the
    wrench the controller uses (hysteresis), and back when it is released."""

    mode: Literal["fixed", "contact"] = "fixed"
    """``fixed``: the gains of ``idapbc`` throughout; ``contact``: switched on contact."""
    N_contact: SpdMatrix3 | None = None
    """``N`` in contact (kg m^2; required with ``mode = "contact"``)."""
    K_bar_R_contact: SpdMatrix3 | None = None
    """``K_bar_R`` in contact (N m s/rad; unset: the free-flight ``K_bar_R``)."""
    contact_on_N: PositiveFloat = 1.0
    """Contact is detected when the controller's force exceeds this (N)."""
    contact_off_N: NonNegFloat = 0.3
    """... and released when it falls below this (N; below ``contact_on_N``)."""
    ramp_s: NonNegFloat = 0.05
    """Time of a full blend (s; 0 switches at once)."""

    @model_validator(mode="after")
    def _check(self) -> ImpedanceScheduleConfig:
        if self.contact_off_N >= self.contact_on_N:
            raise ValueError(f"contact_off_N ({self.contact_off_N:g}) must be below "
                             f"contact_on_N ({self.contact_on_N:g}): the hysteresis band")
        if self.mode == "contact" and self.N_contact is None:
            raise ValueError("mode = 'contact' needs N_contact, the desired inertia in contact")
        return self


class EnergyTankConfig(StrictModel):
    """Energy tank around the variable impedance (:mod:`aphi.control.impedance`): it
    harvests ``harvest_fraction`` of the energy the controller dissipates and pays for the
    energy that switching ``N`` injects; below ``min_level_J`` the switching slows down."""

    enabled: bool = False
    """Use the tank: switching ``N`` is paid from it, and slows down when it runs low."""
    capacity_J: PositiveFloat = 0.5
    """Largest energy the tank holds (J); harvest beyond it is dropped."""
    initial_J: NonNegFloat = 0.1
    """Energy in the tank at the start (J), between ``min_level_J`` and ``capacity_J``."""
    min_level_J: PositiveFloat = 0.001
    """Level below which the tank pays nothing more (J): switching then slows down so that it never
    empties."""
    harvest_fraction: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 1.0
    """Fraction (0-1) of the energy the controller's damping dissipates that the tank
    stores."""
    actuator_port: bool = True
    """On the rotor model, also meter the actuator port (the rotors' deviation from the
    IDA-PBC input, from the controller's motor model) and pay it from the tank; what the tank
    cannot pay is logged as unpaid (``tank_actuator_unpaid_J``). No effect without rotors."""

    @model_validator(mode="after")
    def _check(self) -> EnergyTankConfig:
        if not self.min_level_J < self.capacity_J:
            raise ValueError(f"min_level_J ({self.min_level_J:g}) must be below capacity_J "
                             f"({self.capacity_J:g})")
        if not self.min_level_J <= self.initial_J <= self.capacity_J:
            raise ValueError(f"initial_J ({self.initial_J:g}) must lie between min_level_J "
                             f"({self.min_level_J:g}) and capacity_J ({self.capacity_J:g})")
        return self


def remark1_margin(K_bar_R: np.ndarray, k_d: float, N: np.ndarray) -> float:
    """The smallest eigenvalue of (the symmetric part of) ``K_bar_R - k_d N``: Remark 1 (the
    injected damping dissipates) holds when it is positive.

    Parameters
    ----------
    K_bar_R : ndarray
        ``(3, 3)`` target rotational damping (N m s).
    k_d : float
        Damping injection gain.
    N : ndarray
        ``(3, 3)`` apparent rotational inertia (kg m^2).
    """
    s = np.asarray(K_bar_R, dtype=float) - float(k_d) * np.asarray(N, dtype=float)
    return float(np.linalg.eigvalsh(0.5 * (s + s.T))[0])


class IdaPbcConfig(StrictModel):
    """IDA-PBC gains (paper eqs. (16)-(29), Remark 1).

    The closed loop (derivations, eq. (28)) is
    ``N eta_dd = -K_p (eta - eta*) - K_bar_R eta_d + tau_ext``
    and ``m_d p_dd = m_d g e3 - k_bar_T P p_d + P f + (m_d/m)(I - P) f - (m_d/m) R e3 u_o,t``.
    """

    m_d: PositiveFloat = 1.49
    """Desired (apparent) mass along the thrust axis (kg). It does not follow
    ``vehicle.m``: set both for your vehicle (at ``m_d = m`` a wrench-measurement error does
    not reach the translation, Sec. 2.4; ``aphi config check`` says when they differ)."""
    N: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.008, 0.008, 0.0274]))
    """Desired rotational inertia in Euler coordinates (kg m^2)."""
    K_p: SpdMatrix3 = Field(default_factory=lambda: np.diag([2.0, 2.0, 1.0]))
    """Rotational stiffness of ``bar V_d = 1/2 eta_e^T K_p eta_e`` (N m / rad)."""
    K_bar_R: Matrix3 = Field(default_factory=lambda: np.diag([0.15, 0.15, 0.2]))
    """Desired rotational damping (N m s / rad)."""
    k_d: PositiveFloat = 1.0
    """Pre-compensation damping of (8)-(9) (1/s)."""
    k_bar_T: NonNegFloat = 0.5
    """Desired translational damping along the thrust axis (N s / m); 0 injects none."""
    schedule: ImpedanceScheduleConfig = Field(default_factory=ImpedanceScheduleConfig)
    """Variable impedance: ``N``, ``K_bar_R`` switched on contact."""
    tank: EnergyTankConfig = Field(default_factory=EnergyTankConfig)
    """Energy tank that pays for the switching."""


    @field_validator("K_bar_R")
    @classmethod
    def _pd(cls, v: np.ndarray) -> np.ndarray:
        eig = np.linalg.eigvals(0.5 * (v + v.T))
        if np.min(eig.real) <= 0.0:
            raise ValueError(f"K_bar_R must be positive definite (eigenvalues {eig.real.tolist()})")
        return v

    @model_validator(mode="after")
    def _contact_gains(self) -> IdaPbcConfig:
        sch = self.schedule
        if sch.K_bar_R_contact is not None:
            self._pd(sch.K_bar_R_contact)
        if sch.mode == "contact" and sch.N_contact is not None:
            kb = self.K_bar_R if sch.K_bar_R_contact is None else sch.K_bar_R_contact
            if remark1_margin(kb, self.k_d, sch.N_contact) <= 0.0:
                raise ValueError(
                    "schedule: Remark 1 fails at the contact gains (K_bar_R_contact - k_d "
                    "N_contact is not positive definite), so K_R would be indefinite along the "
                    "blend; lower k_d or raise K_bar_R_contact")
        return self

    @model_validator(mode="after")
    def _remark1(self) -> IdaPbcConfig:
        if not self.remark1_holds:
            warnings.warn(
                "Remark 1 does not hold: K_bar_R - k_d N is not positive definite, so "
                "K_R = N^-1 (K_bar_R - k_d N) N^-1 is indefinite (eigenvalues "
                f"{np.linalg.eigvalsh(self.K_R).tolist()}). The closed loop still has damping "
                "K_bar_R, but the injected damping u_di is not dissipative by itself; lower k_d "
                "below min eig(N^-1 K_bar_R).",
                Remark1Warning,
                stacklevel=2,
            )
        return self

    @property
    def K_R(self) -> np.ndarray:
        """Remark 1, eq. (26): ``K_R = N^-1 (K_bar_R - k_d N) N^-1``."""
        n_inv = np.linalg.inv(self.N)
        return np.asarray(n_inv @ (self.K_bar_R - self.k_d * self.N) @ n_inv)

    def k_T(self, m: float) -> float:
        """Remark 1, eq. (26): ``k_T = (m / m_d)^2 k_bar_T``.

        Parameters
        ----------
        m : float
            The vehicle's mass (kg).
        """
        return (m / self.m_d) ** 2 * self.k_bar_T

    @property
    def remark1_margin(self) -> float:
        """The smallest eigenvalue of (the symmetric part of) ``K_bar_R - k_d N``: Remark 1
        holds when it is positive (:func:`remark1_margin`)."""
        return remark1_margin(self.K_bar_R, self.k_d, self.N)

    @property
    def remark1_holds(self) -> bool:
        return self.remark1_margin > 0.0


class TrackerConfig(StrictModel):
    """High-level position tracker (paper Sec. 4.3, eqs. (73)-(76) as corrected in the notes)."""

    K_p_pos: Vector3 = Field(default_factory=lambda: np.array([2.0, 2.0, 9.0]))
    """Position gains per world axis (1/s^2)."""
    K_d_pos: Vector3 = Field(default_factory=lambda: np.array([2.4, 2.4, 6.0]))
    """Velocity gains per world axis (1/s)."""
    K_i_pos: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Integral gains per world axis (1/s^3). 0 is the paper's PD tracker; the contact
    experiments use it in place of the pilot who corrected the drift by joystick."""
    integral_limit_mps2: PositiveFloat = 3.0
    """Anti-windup: bound on ``|K_i int(p_d - p) dt|`` per axis (m/s^2)."""
    tilt_limit_rad: Annotated[float, Field(gt=0.0, lt=math.pi / 2)] = 0.52326
    """``r_l`` of Sec. 4.3: the soft saturation bounds sin(phi*), sin(theta*) by sin(r_l)."""
    psi_star_rad: FiniteFloat = 0.0
    """Desired yaw (rad)."""
    contact_torque_feedforward: bool = False
    """Shift the attitude set point (roll, pitch and yaw) by ``-K_p^-1 tau`` of the
    controller's measured torque (:func:`aphi.control.tracker.contact_torque_feedforward`): in
    steady contact the vehicle then holds the attitude the tracker asks for instead of turning
    by the target's compliance, so a press at the tool's lever arm does not push it sideways
    and the tip's friction does not yaw it. Off: the paper's tracker."""
    contact_torque_feedforward_time_constant_s: Vector3 = Field(
        default_factory=lambda: np.zeros(3))
    """Time constants (s; roll, pitch, yaw; each in [0, 10]) of first-order low-passes through
    which the feed-forward sees the measured torque. Unfiltered (0, the default), the shift
    cancels the measured torque ``tau_m`` in the closed loop at every frequency, ``N eta_ddot =
    -K_p (eta - eta*) - K_bar_R eta_dot + N T(eta) J^-1 (tau - tau_m)``: the press is static,
    and the shaped inertia ``N`` no longer meets the measured contact torque on that axis. The
    shifted set point is not bounded by ``tilt_limit_rad``.
    Low-passed, ``N`` meets the torques faster than ``1/T``, but in contact the lag closes a
    loop (attitude -> tool-tip force -> torque -> set point); on the ceiling it measured worse
    (docs: ceiling, the feed-forward table)."""
    reference_blend_s: Annotated[float, Field(ge=0.0, le=10.0, allow_inf_nan=False)] = 0.0
    """Duration (s) of a parabolic blend at each corner of a waypoint reference (at most each
    adjacent segment's), so that its velocity is continuous and the control law has no step
    there; 0: sharp corners (the paper's piecewise-linear reference)."""

    @field_validator("K_p_pos", "K_d_pos", "K_i_pos",
                     "contact_torque_feedforward_time_constant_s")
    @classmethod
    def _nonneg(cls, v: np.ndarray, info: object) -> np.ndarray:
        name = getattr(info, "field_name", "gain")
        v = nonnegative_vector(name, v)
        if name.endswith("_s") and np.any(v > 10.0):
            raise ValueError(f"{name} must be at most 10 s per axis, got {v.tolist()}")
        return v


CompensationMethod = Literal["none", "inverse_model", "rotor_speed_feedback"]
COMPENSATION_METHODS: tuple[CompensationMethod, ...] = ("none", "inverse_model",
                                                        "rotor_speed_feedback")


class ActuatorCompensationConfig(StrictModel):
    """Compensation of the motor lag in the control step
    (:mod:`aphi.control.actuator_compensation`), with the controller's own model of the
    actuators (``None``: the plant's value, so plant and controller differ only where set
    here).

    ``method``: ``none`` (the IDA-PBC input is allocated and commanded as is); ``inverse_model``
    and ``rotor_speed_feedback`` work in ``s = Omega^2`` (the rotors' wrench is ``A s``):
    ``Omega_cmd = Omega_hat + tau_hat (ds_des/dt - k (s_hat - s_des)) / (2 Omega_hat)``, with
    ``ds_des/dt`` the derivative of the clipped allocation of the whole control law along the
    vehicle's predicted actual motion, ``k = 1 / tau_hat`` and the controller's motor model for
    ``inverse_model``, ``k = feedback_gain_per_s`` and the speeds of ``rotor_speed_source``
    (the model or the ESC telemetry) for ``rotor_speed_feedback``. Needs
    ``vehicle.rotors.enabled``. The realistic stack uses ``rotor_speed_feedback`` on the model
    unless you set ``method`` (:func:`aphi.config.with_stack`)."""

    method: CompensationMethod = "none"
    """Compensation of the motor lag: ``none``, ``inverse_model`` or ``rotor_speed_feedback`` (see
    above)."""
    tau_up_s: PositiveFloat | None = None
    """The controller's spin-up time constant (s); None: ``vehicle.rotors.tau_motor_s``."""
    tau_down_s: PositiveFloat | None = None
    """The controller's spin-down time constant (s); None: the plant's spin-down one."""
    c_f: PositiveFloat | None = None
    """The controller's thrust coefficient (N s^2); None: ``vehicle.rotors.c_f``."""
    c_t: PositiveFloat | None = None
    """The controller's drag-torque coefficient (N m s^2); None: ``vehicle.rotors.c_t``."""
    rotor_speed_source: Literal["model", "telemetry"] = "model"
    """What ``rotor_speed_feedback`` feeds back: the controller's own first-order motor model
    driven by its commands, or ``vehicle.rotors.telemetry`` (must be enabled)."""
    feedback_gain_per_s: PositiveFloat = 100.0
    """``k`` of ``rotor_speed_feedback`` (1/s): the rotor-speed error decays as ``exp(-k t)``."""
    effectiveness_estimation: bool = False
    """Estimate each rotor's effectiveness from the momentum observer's residual (what the
    observer sees beyond the controller's wrench, in rotor-speed-squared coordinates) and
    allocate with it: a rotor that lost thrust is commanded faster
    (:func:`aphi.control.actuator_compensation.effectiveness_update`). Needs the rotor model
    and a wrench source other than the observers."""
    effectiveness_time_constant_s: PositiveFloat = 0.2
    """Low-pass of the effectiveness estimate (s)."""
    effectiveness_min: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.3
    """Lowest effectiveness the estimate may reach."""
    effectiveness_gate: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.01
    """The estimate holds while the misalignment of the controller's wrench and the
    observer's, expressed as an effectiveness error (the wrench's slope times the wrench
    path's delay, through the allocation), exceeds this: the 1 % default keeps a touch, a
    bounce or a stiff edge from moving it, and lets it follow a steady contact and free
    flight."""
    wrench_derivative_time_constant_s: NonNegFloat | None = None
    """Low-pass (s) on the slope of the controller's wrench that the compensation's derivative
    follows. None: ``1 / (2 pi sensing.ft_pipeline.lowpass_cutoff_hz)``, the bandwidth in
    which the measured wrench is resolved (a faster slope, such as the jump of a stiff
    contact, would only ask for a lead the motors cannot deliver; a much slower one costs the
    lead of the wrench feed-through on smooth pushes); 0: the raw slope of the source's output
    over one control period."""
