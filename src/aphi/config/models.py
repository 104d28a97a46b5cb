"""Typed, validated parameters of aphi (pydantic v2): the root, :class:`AphiConfig`.

Its sections are defined by domain: :mod:`aphi.config.vehicle` (the vehicle, tool and
rotors), :mod:`aphi.config.control` (which controller, IDA-PBC's gains, the tracker, the lag
compensation), :mod:`aphi.config.sensing`, :mod:`aphi.config.simulation` (rates, scheduled
wrenches, contact) and :mod:`aphi.config.experiments` (each experiment's settings), on the
building blocks of :mod:`aphi.config.types`. Every class is importable from here too.

Every quantity is in SI units. Frames are named in the field names: ``_world`` (NED world
frame F_W), ``_body`` (body frame F_B, origin at the CoM), ``_sensor`` (F/T sensor frame F_S).
Matrices are given either as 3 numbers (a diagonal) or as a 3x3 nested list.

Validation errors name the field (pydantic's ``loc``) and the reason, e.g.
``idapbc.N: N must be symmetric positive definite (eigenvalues [...])``.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from aphi.config.control import (
    COMPENSATION_METHODS,
    CONTROL_LAWS,
    ActuatorCompensationConfig,
    CompensationMethod,
    ControlConfig,
    ControlLawName,
    EnergyTankConfig,
    IdaPbcConfig,
    ImpedanceScheduleConfig,
    IndiConfig,
    Remark1Warning,
    TrackerConfig,
)
from aphi.config.experiments import (
    CeilingConfig,
    ControllerComparisonConfig,
    EstimationConfig,
    ExperimentsConfig,
    FaultsConfig,
    HoverPushConfig,
    SurfaceConfig,
    VariableImpedanceConfig,
)
from aphi.config.sensing import (
    FtFallbackConfig,
    FtFaultConfig,
    FtPipelineConfig,
    FtSensorConfig,
    ImuConfig,
    MocapConfig,
    NoiseConfig,
    ObserverConfig,
    SensingConfig,
    UkfConfig,
)
from aphi.config.simulation import ContactConfig, RatesConfig, WrenchProfileConfig
from aphi.config.types import (
    StrictModel,
)
from aphi.config.vehicle import (
    RotorConfig,
    RotorFaultConfig,
    RotorTelemetryConfig,
    ToolConfig,
    VehicleConfig,
)

__all__ = [
    "COMPENSATION_METHODS",
    "CONTROL_LAWS",
    "ActuatorCompensationConfig",
    "AphiConfig",
    "CeilingConfig",
    "CompensationMethod",
    "ContactConfig",
    "ControlConfig",
    "ControlLawName",
    "ControllerComparisonConfig",
    "EnergyTankConfig",
    "EstimationConfig",
    "ExperimentsConfig",
    "FaultsConfig",
    "FtFallbackConfig",
    "FtFaultConfig",
    "FtPipelineConfig",
    "FtSensorConfig",
    "HoverPushConfig",
    "IdaPbcConfig",
    "ImpedanceScheduleConfig",
    "ImuConfig",
    "IndiConfig",
    "MocapConfig",
    "NoiseConfig",
    "ObserverConfig",
    "RatesConfig",
    "Remark1Warning",
    "RotorConfig",
    "RotorFaultConfig",
    "RotorTelemetryConfig",
    "SensingConfig",
    "SurfaceConfig",
    "ToolConfig",
    "TrackerConfig",
    "UkfConfig",
    "VariableImpedanceConfig",
    "VehicleConfig",
    "WrenchProfileConfig",
]


class AphiConfig(StrictModel):
    """Root of the configuration; the ``paper`` preset fills every field."""

    vehicle: VehicleConfig = Field(default_factory=VehicleConfig)
    """The vehicle: rigid body, tool and rotors."""
    control: ControlConfig = Field(default_factory=ControlConfig)
    """Which attitude controller flies: IDA-PBC (the paper's) or INDI, both toward the target
    impedance of ``idapbc``."""
    idapbc: IdaPbcConfig = Field(default_factory=IdaPbcConfig)
    """The IDA-PBC controller's gains, and the target impedance every controller is given."""
    tracker: TrackerConfig = Field(default_factory=TrackerConfig)
    """The position tracker."""
    rates: RatesConfig = Field(default_factory=RatesConfig)
    """Control and physics rates."""
    sensing: SensingConfig = Field(default_factory=SensingConfig)
    """Sensors, estimators and the controller's signal sources."""
    contact: ContactConfig = Field(default_factory=ContactConfig)
    """The tool-tip contact law."""
    actuator_compensation: ActuatorCompensationConfig = Field(
        default_factory=ActuatorCompensationConfig)
    """Compensation of the motor lag."""
    physics: Literal["builtin", "mujoco"] = "builtin"
    """Physics engine of the contact experiments: the built-in RK4 model or MuJoCo."""
    experiments: ExperimentsConfig = Field(default_factory=ExperimentsConfig)
    """The experiments' own settings."""
    seed: Annotated[int, Field(ge=0, le=2**64 - 1)] = 0
    """Seed of every random stream of a run (noise, sensor drift): an integer in
    [0, 2^64 - 1]; distinct seeds give distinct streams
    (:func:`aphi.sensing.noise.seed_streams`)."""

    @model_validator(mode="after")
    def _sensor_rate(self) -> AphiConfig:
        if self.sensing.wrench_source == "ft_sensor":
            self.check_ft_rates()
        return self

    def check_actuators(self) -> None:
        """Raise ValueError unless the actuator compensation and the rotor telemetry can run
        on this configuration (checked before a run: the flight stack may switch the rotor
        model on after loading)."""
        rot, comp = self.vehicle.rotors, self.actuator_compensation
        self.check_controller()
        if comp.effectiveness_estimation and not rot.enabled:
            raise ValueError("actuator_compensation.effectiveness_estimation needs the rotor "
                             "model: set vehicle.rotors.enabled = true (or --stack realistic)")
        if comp.effectiveness_estimation and self.sensing.wrench_source in (
                "observer", "momentum_observer"):
            raise ValueError("actuator_compensation.effectiveness_estimation separates the "
                             "momentum observer's residual from the controller's wrench; with "
                             f"sensing.wrench_source = {self.sensing.wrench_source!r} the two "
                             "are the same estimate")
        if rot.faults and not rot.enabled:
            raise ValueError("vehicle.rotors.faults need the rotor model: set "
                             "vehicle.rotors.enabled = true (or --stack realistic)")
        if comp.method != "none" and not rot.enabled:
            raise ValueError(f"actuator_compensation.method = {comp.method!r} needs the rotor "
                             "model: set vehicle.rotors.enabled = true (or --stack realistic)")
        if (comp.method == "rotor_speed_feedback" and comp.rotor_speed_source == "telemetry"
                and not rot.telemetry.enabled):
            raise ValueError("actuator_compensation.rotor_speed_source = 'telemetry' needs "
                             "vehicle.rotors.telemetry.enabled = true")
        if rot.telemetry.enabled:
            ratio = self.rates.control_hz / rot.telemetry.rate_hz
            if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"vehicle.rotors.telemetry.rate_hz ({rot.telemetry.rate_hz:g}) "
                                 f"must divide rates.control_hz ({self.rates.control_hz:g}) by "
                                 "an integer")

    def check_controller(self) -> None:
        """Raise ValueError unless the chosen controller (``control.law``) can fly this
        configuration: the law's settings' section (``control.<law>``) says what it refuses
        (``check_fits``); IDA-PBC, the base law, flies every valid configuration."""
        section = getattr(self.control, self.control.law, None)
        if section is not None:
            section.check_fits(self)

    def check_ft_rates(self) -> None:
        """Raise ValueError unless the F/T sensor rate fits the physics rate (and Nyquist)."""
        ratio = self.rates.physics_hz / self.sensing.ft_sensor.rate_hz
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"sensing.ft_sensor.rate_hz ({self.sensing.ft_sensor.rate_hz}) must divide "
                f"rates.physics_hz ({self.rates.physics_hz}) by an integer")
        nyq = 0.5 * self.sensing.ft_sensor.rate_hz
        cutoff = self.sensing.ft_pipeline.lowpass_cutoff_hz
        if self.sensing.ft_pipeline.lowpass_order > 0 and cutoff >= nyq:
            raise ValueError(
                f"sensing.ft_pipeline.lowpass_cutoff_hz ({cutoff}) must be below the sensor's "
                f"Nyquist frequency ({nyq} Hz)")
