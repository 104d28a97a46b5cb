"""Which controller flies the vehicle (``[control]``), and the settings of the second one.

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

from typing import Literal

from pydantic import Field

from aphi.config.types import PositiveFloat, StrictModel

__all__ = ["CONTROL_LAWS", "ControlConfig", "ControlLawName", "ControllerComparisonConfig",
           "IndiConfig"]

ControlLawName = Literal["idapbc", "indi"]
CONTROL_LAWS: tuple[ControlLawName, ...] = ("idapbc", "indi")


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


class ControlConfig(StrictModel):
    """The controller of the loop, chosen here and nowhere else."""

    law: ControlLawName = "idapbc"
    """``idapbc``: the paper's IDA-PBC (29) with the pre-compensation (8). ``indi``: the
    attitude by incremental nonlinear dynamic inversion toward the same target impedance; no
    energy tank, variable impedance or motor-lag compensation (those are IDA-PBC's)."""
    indi: IndiConfig = Field(default_factory=IndiConfig)
    """INDI's own settings (used with ``law = "indi"``)."""


class ControllerComparisonConfig(StrictModel):
    """Experiment ``controllers``: IDA-PBC and INDI flown toward the same target impedance
    (beyond the paper): the hover-push cases, INDI's filter, the ceiling slide and, on the rotor
    model, the motor lag and the controller's motor-model error. The commanded-inertia
    tolerance is ``experiments.hover_push.N_tolerance``."""

    indi_cutoff_scan_hz: list[PositiveFloat] = Field(
        default_factory=lambda: [15.0, 30.0, 60.0, 120.0], min_length=2)
    """INDI filter cut-offs (Hz) flown on the hover-push cases."""
    motor_lag_scan_s: list[PositiveFloat] = Field(
        default_factory=lambda: [0.005, 0.02, 0.04, 0.06], min_length=1)
    """Motor time constants (s) flown on the rotor model by both controllers (IDA-PBC with its
    configured lag compensation and with none; the controllers' motor model follows)."""
    ceiling: bool = True
    """Also fly the ceiling slide's two cases with both controllers (built-in physics)."""
