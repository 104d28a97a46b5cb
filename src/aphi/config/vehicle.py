"""The vehicle's configuration (``[vehicle]``): the rigid body, the tool with its F/T sensor
mount and the rotors with their motors, telemetry and faults. SI units; frames in the names
(``_body``, ``_sensor``)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    Field,
    field_validator,
    model_validator,
)

from aphi.config.types import (
    Matrix3,
    NonNegFloat,
    PositiveFloat,
    SpdMatrix3,
    StrictModel,
    Vector3,
    require_rotation,
)

__all__ = ["RotorConfig", "RotorFaultConfig", "RotorTelemetryConfig", "ToolConfig", "VehicleConfig"]


class ToolConfig(StrictModel):
    """Geometry of the F/T sensor and the rigid tool (paper Fig. 3, eqs. (69)-(72), notes).

    ``R_sensor_to_body`` is ``R_S^B = Rx(pi) Rz(pi/4)`` of (69): it maps sensor-frame
    components to body-aligned components. ``d_s_body_m`` is the sensor origin P_S from the CoM
    (body frame, the sensor is above the CoM, NED so ``-z``); ``d_l_sensor_m`` is the tool tip
    P_T from P_S in the sensor frame (paper footnote 8: ``bar d_l``).
    """

    R_sensor_to_body: Matrix3 = Field(
        default_factory=lambda: np.array(
            [[math.sqrt(0.5), -math.sqrt(0.5), 0.0],
             [-math.sqrt(0.5), -math.sqrt(0.5), 0.0],
             [0.0, 0.0, -1.0]]
        )
    )
    """``R_S^B`` of (69): maps sensor-frame components to body-aligned components (a rotation
    matrix)."""
    d_s_body_m: Vector3 = Field(default_factory=lambda: np.array([0.0, 0.0, -0.05]))
    """Sensor origin ``P_S`` from the CoM, body frame (m); the paper's sensor sits above the CoM
    (NED body: ``-z``)."""
    d_l_sensor_m: Vector3 = Field(default_factory=lambda: np.array([0.2, 0.0, 0.15]))
    """Tool tip ``P_T`` from the sensor origin, sensor frame (m): the paper's ``bar d_l`` (footnote
    8). The body-frame lever arm ``d_l_body_m`` is derived from it."""

    @field_validator("R_sensor_to_body")
    @classmethod
    def _rotation(cls, v: np.ndarray) -> np.ndarray:
        return require_rotation("R_sensor_to_body", v)

    @property
    def d_l_body_m(self) -> np.ndarray:
        """``d_l = R_S^B bar d_l``: tip from the sensor origin, body-aligned components (m)."""
        return np.asarray(self.R_sensor_to_body @ self.d_l_sensor_m, dtype=float)

    @property
    def tip_body_m(self) -> np.ndarray:
        """Tool tip from the CoM in the body frame: ``d_s + d_l`` (m)."""
        return np.asarray(self.d_s_body_m + self.d_l_body_m, dtype=float)


class RotorTelemetryConfig(StrictModel):
    """Rotor-speed measurement of the ESCs (telemetry): each rotor's speed sampled at
    ``rate_hz`` (a divisor of the control rate), with white noise and a delay (rounded to
    whole control periods). Off by default. The defaults are estimates for ESC telemetry of a
    closed-loop speed controller (the paper gives none)."""

    enabled: bool = False
    """Measure the rotor speeds (needed by ``actuator_compensation.rotor_speed_source =
    "telemetry"``)."""
    rate_hz: PositiveFloat = 500.0
    """Sampling rate of the telemetry (Hz); must divide ``rates.control_hz``."""
    noise_std_radps: NonNegFloat = 5.0
    """White noise per sample (rad/s); 5 rad/s is about 1 % of the hover speed."""
    delay_s: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.002
    """Delay of the telemetry (s), at most 1 s (a delay line of that many control steps is
    kept)."""


class RotorFaultConfig(StrictModel):
    """A rotor fault over ``[start_s, start_s + duration_s)``: the rotor produces
    ``effectiveness`` of its thrust and drag torque, or (``stuck``) its speed freezes at its
    value when the fault starts. Needs the rotor model."""

    rotor: Annotated[int, Field(ge=0, le=3)]
    """Index of the faulty rotor (0-3; the order of :func:`aphi.model.rotors.allocation_matrix`)."""
    start_s: NonNegFloat
    """Start of the fault (s of simulated time)."""
    duration_s: PositiveFloat
    """Duration of the fault (s)."""
    effectiveness: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.7
    """Fraction of its thrust and drag torque the rotor still produces (0-1)."""
    stuck: bool = False
    """Freeze the rotor's speed at its value when the fault starts (``effectiveness`` is then not
    used)."""


class RotorConfig(StrictModel):
    """Rotors and motors (paper Fig. 1, Sec. 4.1). Off by default: the plant then receives
    ``[u_t, u_r]`` exactly. The values are estimates for the paper's MikroKopter quadrotor
    (1.49 kg, 10-inch propellers, BL-Ctrl 2.0 with the LAAS speed controller): hover at
    ``Omega = sqrt(m g / (4 c_f))`` = 605 rad/s (5 800 rpm), thrust-to-weight 2.7 at
    ``omega_max``, drag/thrust ratio ``c_t / c_f`` = 16 mm.

    The motor is first order, ``Omega_dot = (Omega_cmd - Omega) / tau`` with ``tau`` =
    ``tau_motor_s`` while the rotor speeds up and ``tau_motor_down_s`` while it slows down.
    **Both are estimates**: no public source gives the time constant of the paper's closed-loop
    speed-controlled ESCs; 30 ms (an open-loop ESC with 10-inch propellers, as on x500-class
    vehicles) is kept as the stress case; simulators use 12.5 ms up / 25 ms down (RotorS,
    PX4 Gazebo) to 50 ms (PX4 SIH, Flightmare)."""

    enabled: bool = False
    """Simulate the rotors and motors (allocation, speed limits, motor lag); off: the plant
    receives ``[u_t, u_r]`` exactly."""
    layout: Literal["plus", "x"] = "plus"
    """Rotor layout: ``plus`` (a rotor on each body axis) or ``x`` (rotors at 45 deg)."""
    arm_m: PositiveFloat = 0.25
    """``d_p``: rotor distance from the CoM (m)."""
    c_f: PositiveFloat = 1.0e-5
    """Thrust coefficient ``f_i = c_f Omega_i^2`` (N s^2)."""
    c_t: PositiveFloat = 1.6e-7
    """Drag-torque coefficient ``tau_i = c_t Omega_i^2`` (N m s^2)."""
    omega_min_radps: NonNegFloat = 100.0
    """Lowest rotor speed (rad/s): the motors idle there and never stop in flight."""
    omega_max_radps: PositiveFloat = 1000.0
    """Highest rotor speed (rad/s): commands beyond it saturate (priority saturation of the
    allocation)."""
    tau_motor_s: PositiveFloat = 0.03
    """Motor time constant while spinning up (and down, unless ``tau_motor_down_s``), s."""
    tau_motor_down_s: PositiveFloat | None = None
    """Time constant while spinning down (s); None: ``tau_motor_s``. Real ESCs brake slower
    than they accelerate (e.g. 25 ms against 12.5 ms)."""
    telemetry: RotorTelemetryConfig = Field(default_factory=RotorTelemetryConfig)
    """Rotor-speed measurement (ESC telemetry)."""
    faults: list[RotorFaultConfig] = Field(default_factory=list)
    """Rotor faults (loss of effectiveness, a stuck rotor)."""
    spin_first: Literal[1, -1] = 1
    """Spin of the first rotor (front for ``plus``, front-right for ``x``); the others
    alternate. ``1``: it turns counter-clockwise seen from above (its rotation vector points
    up, along ``-z_B``); the drag on it reacts on the body as a yaw torque
    ``+c_t Omega^2`` about ``z_B`` (clockwise seen from above). ``-1``: the mirror image."""

    @model_validator(mode="after")
    def _range(self) -> RotorConfig:
        if self.omega_min_radps >= self.omega_max_radps:
            raise ValueError("omega_min_radps must be below omega_max_radps")
        return self

    @property
    def tau_down_s(self) -> float:
        """The spin-down time constant (s)."""
        return float(self.tau_motor_down_s if self.tau_motor_down_s is not None
                     else self.tau_motor_s)


class VehicleConfig(StrictModel):
    """Rigid-body parameters of the quadrotor (paper Fig. 4, Sec. 4.1)."""

    m: PositiveFloat = 1.49
    """Mass (kg), F/T sensor and tool included."""
    M_qr: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.01708, 0.0172, 0.0274]))
    """Rotational inertia about the CoM, body frame (kg m^2)."""
    g: PositiveFloat = 9.81
    """Gravity (m/s^2), acting along +z of NED."""
    tool: ToolConfig = Field(default_factory=ToolConfig)
    """Geometry of the F/T sensor and the tool."""
    rotors: RotorConfig = Field(default_factory=RotorConfig)
    """Rotors and motors (off by default)."""
