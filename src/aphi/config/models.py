"""Typed, validated parameters of aphi (pydantic v2).

Every quantity is in SI units. Frames are named in the field names: ``_world`` (NED world
frame F_W), ``_body`` (body frame F_B, origin at the CoM), ``_sensor`` (F/T sensor frame F_S).
Matrices are given either as 3 numbers (a diagonal) or as a 3x3 nested list.

Validation errors name the field (pydantic's ``loc``) and the reason, e.g.
``idapbc.N: N must be symmetric positive definite (eigenvalues [...])``.
"""

from __future__ import annotations

import math
import warnings
from typing import Annotated, Literal

import numpy as np
from pydantic import BeforeValidator, Field, PlainSerializer, field_validator, model_validator

from aphi.config.control import ControlConfig, ControllerComparisonConfig
from aphi.config.types import (
    FiniteFloat,
    Matrix3,
    NonNegFloat,
    PositiveFloat,
    SpdMatrix3,
    StateSource,
    StrictModel,
    Vector3,
    WrenchSource,
    _as_vector,
    _to_list,
    require_rotation,
)

__all__ = [
    "ActuatorCompensationConfig",
    "AphiConfig",
    "ControlConfig",
    "FtPipelineConfig",
    "FtSensorConfig",
    "HoverPushConfig",
    "IdaPbcConfig",
    "RatesConfig",
    "Remark1Warning",
    "RotorConfig",
    "RotorTelemetryConfig",
    "ToolConfig",
    "TrackerConfig",
    "VehicleConfig",
    "WrenchProfileConfig",
]


class Remark1Warning(UserWarning):
    """Remark 1 of the paper does not hold: ``K_R = N^-1 (K_bar_R - k_d N) N^-1`` is not PD."""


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
            m = kb - self.k_d * sch.N_contact
            if np.linalg.eigvalsh(0.5 * (m + m.T))[0] <= 0.0:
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
        """Remark 1, eq. (26): ``k_T = (m / m_d)^2 k_bar_T``."""
        return (m / self.m_d) ** 2 * self.k_bar_T

    @property
    def remark1_holds(self) -> bool:
        s = self.K_bar_R - self.k_d * self.N
        return bool(np.linalg.eigvalsh(0.5 * (s + s.T))[0] > 0.0)


def _nonneg_vec(name: str, v: np.ndarray) -> np.ndarray:
    if np.any(v < 0.0):
        raise ValueError(f"{name} must be >= 0, got {v.tolist()}")
    return v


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
        v = _nonneg_vec(name, v)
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


Vector6 = Annotated[
    np.ndarray,
    BeforeValidator(lambda v: _as_vector(v, 6)),
    PlainSerializer(_to_list, return_type=list),
]


class NoiseConfig(StrictModel):
    """Measurement noise of the paper: on the state used by controller, tracker and observers
    (34), and on a directly measured wrench (51) (the ``true`` wrench source).

    ``kind = "gaussian"``: the levels are standard deviations; ``"uniform"``: bounds of a
    uniform distribution ``[-level, level]`` (the paper's bounded noise). Per-axis levels.
    """

    kind: Literal["gaussian", "uniform"] = "gaussian"
    """Distribution of the noise: ``gaussian`` (levels are standard deviations) or ``uniform``
    (levels are bounds)."""
    position_m: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Noise on the position the controller sees, per world axis (m)."""
    attitude_rad: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Noise on the Euler angles the controller sees, roll, pitch, yaw (rad)."""
    velocity_mps: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Noise on the velocity the controller sees, per world axis (m/s)."""
    euler_rate_radps: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Noise on the Euler-angle rates the controller sees (rad/s)."""
    attitude_bias_rad: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Constant attitude error of the state estimate (any sign), e.g. a motion-capture/IMU
    misalignment: the low-frequency part of the attitude error, which white noise lacks."""
    wrench: Vector6 = Field(default_factory=lambda: np.zeros(6))
    """``[f world (N), tau body (N m)]`` noise of the ``true`` wrench source (51)."""

    @field_validator("position_m", "attitude_rad", "velocity_mps", "euler_rate_radps", "wrench")
    @classmethod
    def _nonneg(cls, v: np.ndarray, info: object) -> np.ndarray:
        return _nonneg_vec(getattr(info, "field_name", "noise"), v)


class FtSensorConfig(StrictModel):
    """Onboard 6D F/T sensor between the body and the rigid tool (paper Sec. 3.2, 4.2).

    Sign convention: the sensor reports, in its own frame ``F_S`` and about its origin ``P_S``,
    the wrench ``[f, tau]`` that the tool exerts on the robot. A downward push on the tool tip
    therefore reads as a force pointing down in the world. Defaults: an FTSens-like sensor.
    """

    rate_hz: PositiveFloat = 1000.0
    """Sampling rate; ``physics_hz`` must be an integer multiple of it."""
    noise_std: Vector6 = Field(default_factory=lambda: np.array([0.05, 0.05, 0.08,
                                                                0.003, 0.003, 0.002]))
    """White noise per axis, sensor frame (N, N m)."""
    offset: Vector6 = Field(default_factory=lambda: np.array([0.4, -0.3, 0.6,
                                                             0.02, -0.015, 0.01]))
    """Constant offset at power-on, sensor frame (N, N m)."""
    drift_std_per_sqrt_s: Vector6 = Field(default_factory=lambda: np.array(
        [0.005, 0.005, 0.008, 0.0003, 0.0003, 0.0002]))
    """Random-walk drift of the offset (N/sqrt(s), N m/sqrt(s))."""
    range: Vector6 = Field(default_factory=lambda: np.array([100.0, 100.0, 150.0,
                                                            2.0, 2.0, 2.0]))
    """Measurement range per axis, sensor frame (N, N m); beyond it the reading saturates
    and is flagged."""
    tool_mass_kg: NonNegFloat = 0.0
    """Mass of the tool beyond the sensor (part of ``m``); the paper neglects it."""
    tool_com_sensor_m: Vector3 = Field(default_factory=lambda: np.array([0.1, 0.0, 0.075]))
    """Tool centre of mass from ``P_S``, sensor frame (m); default half-way to the tip."""

    @field_validator("noise_std", "drift_std_per_sqrt_s")
    @classmethod
    def _nonneg(cls, v: np.ndarray, info: object) -> np.ndarray:
        return _nonneg_vec(getattr(info, "field_name", "level"), v)

    @field_validator("range")
    @classmethod
    def _positive(cls, v: np.ndarray) -> np.ndarray:
        if np.any(v <= 0.0):
            raise ValueError(f"range must be > 0 on every axis, got {v.tolist()}")
        return v


class FtPipelineConfig(StrictModel):
    """Causal F/T processing (Sec. 3.2-3.3, Fig. 5): low-pass, online bias removal, frames.

    The low-pass is a Butterworth filter of ``lowpass_order`` (0 = none) and cut-off
    ``lowpass_cutoff_hz`` at the sensor rate, unit DC gain. The bias (sensor frame) is learned
    by an exponential average of the filtered signal with time constant ``bias_time_constant_s``
    while the robot is in free flight, and frozen in contact. Contact is taken from the signal
    (``|f| > contact_force_N`` or ``|tau| > contact_torque_Nm`` after bias removal, held for
    ``contact_hold_s``) or from the simulator's flag (``contact_detection = "flag"``). During the
    first ``bias_initial_window_s`` the robot is assumed free (tare at start-up).
    """

    lowpass_order: Annotated[int, Field(ge=0, le=8)] = 2
    """Order of the Butterworth low-pass (0-8; 0: no filter)."""
    lowpass_cutoff_hz: PositiveFloat = 25.0
    """Cut-off of the low-pass (Hz), below the sensor's Nyquist frequency."""
    bias_time_constant_s: PositiveFloat = 0.5
    """Time constant of the bias estimate's exponential average in free flight (s)."""
    bias_initial_window_s: NonNegFloat = 0.5
    """Start-up window (s) in which the robot is taken to be free and the bias is tared."""
    contact_detection: Literal["signal", "flag"] = "signal"
    """How contact is detected (the bias freezes in contact): ``signal`` (from the thresholds
    below) or ``flag`` (the simulator's contact flag)."""
    contact_force_N: PositiveFloat = 0.3
    """About 20 x the filtered force noise of the default sensor."""
    contact_torque_Nm: PositiveFloat = 0.02
    """About 20 x the filtered torque noise; a pure torque below it is taken as free flight
    and learned into the bias."""
    contact_hold_s: NonNegFloat = 0.3
    """A detected contact is held this long after the signal drops below the thresholds (s)."""


class ObserverConfig(StrictModel):
    """Lyapunov wrench observer (63)-(64) and the momentum-observer baseline.

    ``c_o``: the paper's scalar gain or 6 per-axis gains (``L = diag(c_o) B^-1``); the error
    decays as ``expm(-c_o B^-1 t)``. ``momentum_gain``: the baseline's gains (1/s), error
    ``exp(-K t)``. ``mass_error`` / ``inertia_error``: relative errors of the observers' model
    (``m_hat = (1 + mass_error) m``), to reproduce the paper's "offset from model error".
    """

    c_o: PositiveFloat | Vector6 = 10.0
    """Gain of the Lyapunov observer (63)-(64): one number or 6 per-axis values (the error decays
    as ``expm(-c_o B^-1 t)``)."""
    momentum_gain: PositiveFloat | Vector6 = 10.0
    """Gains of the momentum-observer baseline (1/s): one number or 6 per-axis values (error
    ``exp(-K t)``)."""
    mass_error: Annotated[float, Field(gt=-1.0, lt=1.0, allow_inf_nan=False)] = 0.0
    """Relative mass error of the observers' model, ``m_hat = (1 + mass_error) m`` (-1 to 1)."""
    inertia_error: Annotated[float, Field(gt=-1.0, lt=1.0, allow_inf_nan=False)] = 0.0
    """Relative inertia error of the observers' model, ``M_hat = (1 + inertia_error) M_qr`` (-1 to
    1)."""

    @field_validator("c_o", "momentum_gain")
    @classmethod
    def _positive(cls, v: float | np.ndarray, info: object) -> float | np.ndarray:
        if isinstance(v, np.ndarray) and np.any(v <= 0.0):
            name = getattr(info, "field_name", "gain")
            raise ValueError(f"{name} must be > 0 on every axis, got {v.tolist()}")
        return v

    def gains(self, name: str) -> np.ndarray:
        """The gain ``name`` as 6 per-axis values."""
        return np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (6,)).copy()


class ImuConfig(StrictModel):
    """Onboard IMU, sampled at the control rate (the paper's 1 kHz, Sec. 4.1). White noise is
    per sample; the biases start at the given values and drift as random walks. Defaults: a
    MEMS IMU of the MPU-6000 class (noise densities 4e-3 m/s^2/sqrt(Hz), 1e-4 rad/s/sqrt(Hz) over
    a ~150 Hz bandwidth), without rotor vibration, which on a real airframe raises the
    accelerometer noise by an order of magnitude."""

    acc_noise_std_mps2: NonNegFloat = 0.05
    """White noise of the accelerometer per sample (m/s^2)."""
    gyro_noise_std_radps: NonNegFloat = 0.003
    """White noise of the gyro per sample (rad/s)."""
    acc_bias_mps2: Vector3 = Field(default_factory=lambda: np.array([0.05, -0.03, 0.08]))
    """Initial accelerometer bias (body frame)."""
    gyro_bias_radps: Vector3 = Field(default_factory=lambda: np.array([0.002, -0.001, 0.0015]))
    """Initial gyro bias (body frame)."""
    acc_bias_walk_mps2_per_sqrt_s: NonNegFloat = 1.0e-3
    """Random walk of the accelerometer bias (m/s^2 per sqrt(s))."""
    gyro_bias_walk_radps_per_sqrt_s: NonNegFloat = 1.0e-4
    """Random walk of the gyro bias (rad/s per sqrt(s))."""


class MocapConfig(StrictModel):
    """Motion capture (the paper's 120 Hz, Sec. 4.1): position noise (world), attitude noise as
    a body rotation vector, a latency, and dropouts (random, or in windows ``[t0, t1)`` s).
    Defaults: a Vicon-class system (sub-millimetre, ~0.1 deg); the latency is an estimate
    (capture, processing and radio link), the paper gives none."""

    rate_hz: PositiveFloat = 120.0
    """Rate of the motion-capture samples (Hz)."""
    position_std_m: NonNegFloat = 5.0e-4
    """Position noise per world axis (m)."""
    attitude_std_rad: NonNegFloat = 2.0e-3
    """Attitude noise, a body rotation vector per axis (rad)."""
    latency_s: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.01
    """Latency of each pose (s): the time from the capture to its use by the state
    estimator, rounded to whole control periods in the loop; at most 1 s (the estimator keeps
    a delay line of that many control steps)."""
    dropout_probability: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)] = 0.0
    """Probability that a sample is lost (0 to below 1)."""
    dropout_windows_s: list[tuple[float, float]] = Field(default_factory=list)
    """Windows ``[t0, t1)`` (s) in which no sample arrives."""

    @field_validator("dropout_windows_s")
    @classmethod
    def _windows(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for a, b in v:
            if not (math.isfinite(a) and math.isfinite(b) and b > a):
                raise ValueError(f"dropout_windows_s: each window must be [t0, t1] with "
                                 f"t1 > t0, got [{a}, {b}]")
        return v


class UkfConfig(StrictModel):
    """Unscented Kalman filter on the manifold (:mod:`aphi.sensing.ukf`). The filter assumes
    the IMU and motion-capture noise of the models above times ``*_noise_scale`` (1 = the
    truth); its initial estimate is the true initial state plus ``initial_*_error``, with the
    standard deviations ``initial_*_std``."""

    alpha: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 1.0
    """Spread ``alpha`` of the sigma points (0 to 1)."""
    beta: NonNegFloat = 2.0
    """``beta`` of the scaled unscented transform (2 is optimal for Gaussian priors)."""
    kappa: NonNegFloat = 0.0
    """Scaled unscented transform; the defaults give non-negative weights (a positive
    semi-definite covariance by construction)."""
    imu_noise_scale: PositiveFloat = 1.0
    """The filter's IMU noise, a factor on ``sensing.imu``'s (1: the truth)."""
    mocap_noise_scale: PositiveFloat = 1.0
    """The filter's motion-capture noise, a factor on ``sensing.mocap``'s (1: the truth)."""
    initial_position_error_m: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Error of the filter's initial position (world, m)."""
    initial_velocity_error_mps: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Error of the filter's initial velocity (world, m/s)."""
    initial_attitude_error_rad: Vector3 = Field(default_factory=lambda: np.zeros(3))
    """Body rotation vector of the initial attitude error."""
    initial_position_std_m: PositiveFloat = 0.01
    """Initial standard deviation of the position estimate (m)."""
    initial_velocity_std_mps: PositiveFloat = 0.05
    """Initial standard deviation of the velocity estimate (m/s)."""
    initial_attitude_std_rad: PositiveFloat = 0.02
    """Initial standard deviation of the attitude estimate (rad)."""
    initial_acc_bias_std_mps2: PositiveFloat = 0.1
    """Initial standard deviation of the accelerometer-bias estimate (m/s^2)."""
    initial_gyro_bias_std_radps: PositiveFloat = 0.005
    """Initial standard deviation of the gyro-bias estimate (rad/s)."""


FtFaultKind = Literal["stuck", "nan", "dropout", "saturation", "bias_jump"]


class FtFaultConfig(StrictModel):
    """A fault injected into the F/T sensor's raw samples over ``[start_s, start_s +
    duration_s)`` (:mod:`aphi.sensing.ft_health`): ``stuck`` repeats the last sample before the
    fault, ``nan`` makes every sample NaN, ``dropout`` delivers none, ``saturation`` clips the
    forces at ``level_N`` and the torques at ``level_Nm`` (flagged as saturated), and
    ``bias_jump`` adds ``bias`` (sensor frame, ``[N, N m]``)."""

    kind: FtFaultKind
    """The fault: ``stuck``, ``nan``, ``dropout``, ``saturation`` or ``bias_jump`` (see above)."""
    start_s: NonNegFloat
    """Start of the fault (s of simulated time)."""
    duration_s: PositiveFloat
    """Duration of the fault (s)."""
    level_N: PositiveFloat = 1.0
    """Force level of a ``saturation`` fault (N)."""
    level_Nm: PositiveFloat = 0.1
    """Torque level of a ``saturation`` fault (N m)."""
    bias: Vector6 = Field(default_factory=lambda: np.zeros(6))
    """Offset of a ``bias_jump`` fault, sensor frame ``[N, N m]``."""


class FtFallbackConfig(StrictModel):
    """Health monitor of the F/T sensor and fallback of the controller's wrench to the
    Lyapunov wrench observer (:mod:`aphi.sensing.ft_health`). The sensor is unhealthy after
    ``bad_samples`` non-finite or saturated samples in a row, ``stuck_samples`` identical
    samples in a row, no sample for ``timeout_s``, or a disagreement with the observer above
    ``disagreement_N`` for ``disagreement_s``; healthy again after ``recover_s`` of none."""

    enabled: bool = False
    """Monitor the sensor and switch the controller's wrench to the observer while it is
    unhealthy."""
    bad_samples: Annotated[int, Field(ge=1)] = 3
    """Non-finite or saturated samples in a row that make the sensor unhealthy."""
    stuck_samples: Annotated[int, Field(ge=2)] = 10
    """Identical samples in a row that make the sensor unhealthy."""
    timeout_s: PositiveFloat = 0.01
    """Time without a sample that makes the sensor unhealthy (s)."""
    disagreement_N: PositiveFloat = 2.0
    """Force disagreement with the observer that, held for ``disagreement_s``, makes the sensor
    unhealthy (N)."""
    disagreement_s: PositiveFloat = 0.2
    """How long the disagreement must last (s)."""
    recover_s: PositiveFloat = 0.2
    """Time without a symptom after which the sensor is healthy again (s)."""


class SensingConfig(StrictModel):
    """Where the controller's wrench and state come from.

    ``state_source``: ``"true"`` gives the controller, tracker and observers the true state
    plus the noise (34) of ``noise``; ``"estimated"`` gives them the UKF's estimate from the
    IMU and motion capture (``noise`` is then not applied to the state)."""

    wrench_source: WrenchSource = "true"
    """The wrench the controller uses: ``true`` (the true wrench plus ``noise.wrench``),
    ``ft_sensor`` (the onboard sensor through the pipeline), ``observer`` (the Lyapunov
    observer) or ``momentum_observer``."""
    state_source: StateSource = "true"
    """The state the controller uses: ``true`` (plus ``noise``) or ``estimated`` (the UKF)."""
    imu: ImuConfig = Field(default_factory=ImuConfig)
    """IMU model."""
    mocap: MocapConfig = Field(default_factory=MocapConfig)
    """Motion-capture model."""
    ukf: UkfConfig = Field(default_factory=UkfConfig)
    """State estimator."""

    @model_validator(mode="after")
    def _estimator_noise(self) -> SensingConfig:
        if self.state_source == "estimated":
            for name in ("position_std_m", "attitude_std_rad"):
                if getattr(self.mocap, name) <= 0.0:
                    raise ValueError(
                        f"mocap.{name} must be > 0 with state_source = 'estimated' (the "
                        "filter needs a positive measurement noise)")
        return self
    noise: NoiseConfig = Field(default_factory=NoiseConfig)
    """Noise on the true state and wrench (the paper's (34) and (51))."""
    ft_sensor: FtSensorConfig = Field(default_factory=FtSensorConfig)
    """The onboard F/T sensor."""
    ft_pipeline: FtPipelineConfig = Field(default_factory=FtPipelineConfig)
    """Processing of the F/T samples."""
    observer: ObserverConfig = Field(default_factory=ObserverConfig)
    """Wrench observers."""
    ft_faults: list[FtFaultConfig] = Field(default_factory=list)
    """Faults injected into the F/T samples."""
    ft_fallback: FtFallbackConfig = Field(default_factory=FtFallbackConfig)
    """Health monitor and fallback to the wrench observer."""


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


class HoverPushConfig(StrictModel):
    """Experiment ``hover-push`` (paper Sec. 4.4, Fig. 7)."""

    hover_position_world_m: Vector3 = Field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    """Hover position (NED world, m; ``z = -1`` is 1 m above the ground)."""
    duration_s: PositiveFloat = 10.0
    """Length of each run (s)."""
    push: list[WrenchProfileConfig] = Field(
        default_factory=lambda: [
            WrenchProfileConfig(
                profile="half_sine", start_s=1.0, duration_s=0.3,
                force_world_N=np.array([0.0, 0.0, 3.0]), point="tool_tip",
            )
        ]
    )
    """The pushes (Fig. 7: a push on top of the tool tip)."""
    N_small: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.008, 0.008, 0.0274]))
    """``N`` of the small-inertia case (kg m^2)."""
    N_big: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.03, 0.03, 0.0274]))
    """``N`` of the big-inertia case (kg m^2)."""
    settle_band: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.02
    """Settling band, a fraction of the peak pitch deviation."""
    damping_scan: list[PositiveFloat] = Field(
        default_factory=lambda: [0.5, 0.75, 1.0, 1.5, 2.0, 3.0], min_length=1
    )
    """Factors on ``K_bar_R`` (roll, pitch) for the scan of where the settling claim holds."""
    motor_lag_scan_s: list[PositiveFloat] = Field(
        default_factory=lambda: [0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06], min_length=1)
    """Motor time constants scanned when the rotor model is on (the realistic stack), for
    each method of ``compensation_scan``."""
    compensation_scan: list[CompensationMethod] = Field(
        default_factory=lambda: list(COMPENSATION_METHODS), min_length=1)
    """Actuator compensations compared when the rotor model is on."""
    tau_mismatch_scan: list[PositiveFloat] = Field(
        default_factory=lambda: [0.5, 0.7, 1.0, 1.3, 1.5], min_length=1)
    """Ratios ``tau_hat / tau`` of the controller's motor model to the plant's scanned when
    the rotor model is on."""
    asymmetric_down_factor: Annotated[float, Field(ge=1.0, allow_inf_nan=False)] = 1.5
    """The model-mismatch scan also flies a plant that spins down this many times slower
    than up, under a controller with a symmetric model (the spin-up constant) and under one
    that knows the asymmetry."""
    asymmetric_up_s: PositiveFloat | None = 0.04
    """Spin-up time constant (s) of that asymmetric plant (None: ``vehicle.rotors.tau_motor_s``);
    with the default factor a 40 ms up / 60 ms down motor."""
    mismatch_claim_error: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.3
    """The model-mismatch claim covers the scan's ratios ``tau_hat / tau`` within
    ``1 +- this`` (the motor constant known to about 30 %)."""
    N_tolerance: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.03
    """Relative error of the identified ``N`` (roll and pitch) within which a case holds the
    commanded inertia on the rotor model (the lag scan's ``holds_up_to_tau_s``, the
    compensation claims, the authority, inertia and heavy-vehicle scans)."""
    authority_rotor_range_radps: tuple[NonNegFloat, PositiveFloat] = (1.0, 3000.0)
    """Rotor speed range (min, max, rad/s) with which the lag scan's points that miss
    ``N_tolerance`` while the compensated command was cut are flown again: if they then hold,
    the rotors' authority, not the compensation, is what limits them."""
    inertia_scan: list[PositiveFloat] = Field(
        default_factory=lambda: [0.004, 0.008, 0.015, 0.03, 0.06], min_length=1)
    """``N`` of roll and pitch (kg m^2) scanned on the rotor model with the configured
    compensation, each point's loop eigenvalues about hover computed before it flies."""
    heavy_vehicle_factor: Annotated[float, Field(gt=1.0, le=4.0, allow_inf_nan=False)] = 1.5
    """On the rotor model both cases also fly a vehicle this many times heavier (mass,
    inertia and the apparent mass ``m_d`` scaled together; rotors, gains and ``N`` kept)."""

    @field_validator("authority_rotor_range_radps")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[0] >= v[1]:
            raise ValueError(f"the minimum ({v[0]:g}) must be below the maximum ({v[1]:g})")
        return v



class EstimationConfig(StrictModel):
    """Experiment ``estimation`` (paper Sec. 3.3, Fig. 5)."""

    duration_s: PositiveFloat = 17.0
    """Length of the run (s)."""
    first_push_s: PositiveFloat = 2.0
    """Start of the first push (s); the F/T bias is tared before it."""
    period_s: PositiveFloat = 2.5
    """Time between the starts of successive pushes (one axis each)."""
    ramp_s: PositiveFloat = 0.3
    """Rise and fall time of each trapezoidal push (s)."""
    hold_s: NonNegFloat = 1.0
    """Time each push is held at its height (s)."""
    amplitudes: Vector6 = Field(default_factory=lambda: np.array([2.0, -2.0, 2.0,
                                                                 0.1, -0.1, 0.05]))
    """Trapezoid heights at the tool tip: force world (N) x, y, z, then torque world (N m).
    The three forces have the same size so that the axes compare fairly."""
    position_noise_m: Vector3 = Field(default_factory=lambda: np.full(3, 0.001))
    """Noise (34) of this experiment on the position (std, m): motion-capture/UKF-like
    levels. Runs as ``sensing.noise.position_m`` unless that is set explicitly."""
    attitude_noise_rad: Vector3 = Field(default_factory=lambda: np.full(3, 0.002))
    """As ``sensing.noise.attitude_rad`` (std, rad)."""
    velocity_noise_mps: Vector3 = Field(default_factory=lambda: np.full(3, 0.01))
    """As ``sensing.noise.velocity_mps`` (std, m/s)."""
    euler_rate_noise_radps: Vector3 = Field(default_factory=lambda: np.full(3, 0.02))
    """As ``sensing.noise.euler_rate_radps`` (std, rad/s)."""
    mass_error: Annotated[float, Field(gt=-1.0, lt=1.0, allow_inf_nan=False)] = 0.03
    """Relative mass error of the observers' model (as ``sensing.observer.mass_error``)."""
    attitude_bias_rad: Vector3 = Field(default_factory=lambda: np.array([0.005, -0.005, 0.0]))
    """Constant attitude-estimate error of the ``biased`` variant (the ``white`` variant has
    none): about 0.3 deg, the order of a motion-capture marker/IMU misalignment."""
    wrench_source: WrenchSource = "ft_sensor"
    """What feeds the controller during the experiment (the paper flew on the sensor); as
    ``sensing.wrench_source``."""

    @field_validator("position_noise_m", "attitude_noise_rad", "velocity_noise_mps",
                     "euler_rate_noise_radps")
    @classmethod
    def _nonneg(cls, v: np.ndarray, info: object) -> np.ndarray:
        return _nonneg_vec(getattr(info, "field_name", "noise"), v)

    @model_validator(mode="after")
    def _fits(self) -> EstimationConfig:
        end = self.first_push_s + 5 * self.period_s + 2 * self.ramp_s + self.hold_s
        if end > self.duration_s:
            raise ValueError(f"the push sequence ends at {end:.2f} s, after duration_s "
                             f"({self.duration_s} s)")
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


class SurfaceConfig(StrictModel):
    """A ceiling ``z = z_c(x)`` (NED, above the robot), the same for every ``y``.

    Built from a flat ceiling at ``z_m`` from ``x_start_m`` over ``length_m`` with a dent (the
    surface recedes upward by ``dent_depth_m`` over ``dent_width_m``, edges rounded over
    ``dent_edge_m``) and then a smooth (raised-cosine) bulge that comes down by
    ``bulge_height_m`` over ``bulge_width_m``; or, if ``table`` is given, from its points
    ``[x_m, z_m]`` (strictly increasing ``x``, linear in between)."""

    z_m: FiniteFloat = -2.0
    """Height of the flat ceiling (NED, m; -2 is 2 m above the ground)."""
    x_start_m: FiniteFloat = -0.5
    """Where the ceiling starts along ``x`` (m)."""
    length_m: PositiveFloat = 1.73
    """Length of the ceiling along ``x`` (m)."""
    dent_center_m: FiniteFloat = 0.1
    """Centre of the dent along ``x`` (m)."""
    dent_width_m: NonNegFloat = 0.3
    """Width of the dent (m; 0: none)."""
    dent_depth_m: NonNegFloat = 0.015
    """How far the dent recedes upward (m)."""
    dent_edge_m: PositiveFloat = 0.06
    """Width of the dent's rounded edges (m; at most half its width)."""
    bulge_center_m: FiniteFloat = 0.75
    """Centre of the bulge along ``x`` (m)."""
    bulge_width_m: NonNegFloat = 0.5
    """Width of the bulge (m; 0: none)."""
    bulge_height_m: NonNegFloat = 0.025
    """How far the bulge comes down (m)."""
    resolution_m: PositiveFloat = 0.002
    """Spacing of the profile's points along ``x`` (m)."""
    table: list[list[FiniteFloat]] | None = None
    """Profile points ``[x_m, z_m]`` (strictly increasing ``x``) in place of the flat ceiling, dent
    and bulge."""

    @model_validator(mode="after")
    def _check(self) -> SurfaceConfig:
        if self.table is not None:
            tab = np.asarray(self.table, dtype=float)
            if tab.ndim != 2 or tab.shape[1] != 2 or tab.shape[0] < 2:
                raise ValueError("table needs at least 2 rows of [x_m, z_m]")
            if np.any(np.diff(tab[:, 0]) <= 0.0):
                raise ValueError("table: x must be strictly increasing (the ceiling must be a "
                                 "function of the horizontal position)")
        else:
            end = self.x_start_m + self.length_m
            for name, c, w in (("dent", self.dent_center_m, self.dent_width_m),
                               ("bulge", self.bulge_center_m, self.bulge_width_m)):
                if w > 0 and (c - w / 2 < self.x_start_m or c + w / 2 > end):
                    raise ValueError(f"the {name} must lie on the ceiling "
                                     f"[{self.x_start_m}, {end}] m")
            if self.dent_width_m > 0 and 2 * self.dent_edge_m > self.dent_width_m:
                raise ValueError("dent_edge_m must be at most half of dent_width_m")
        return self

    def profile(self) -> np.ndarray:
        """The profile table ``(n, 2)``: ``[x (m), z_c (m)]``."""
        if self.table is not None:
            return np.asarray(self.table, dtype=float)
        x = np.arange(self.x_start_m, self.x_start_m + self.length_m + 1e-12,
                      self.resolution_m)
        z = np.full_like(x, self.z_m)
        if self.dent_width_m > 0 and self.dent_depth_m > 0:
            a = np.abs(x - self.dent_center_m)
            half, e = self.dent_width_m / 2, self.dent_edge_m
            w = np.clip((half - a) / e, 0.0, 1.0)          # 0 outside, 1 inside, ramp on edges
            z -= self.dent_depth_m * 0.5 * (1 - np.cos(np.pi * w))
        if self.bulge_width_m > 0 and self.bulge_height_m > 0:
            u = (x - self.bulge_center_m) / (self.bulge_width_m / 2)
            inside = np.abs(u) < 1
            z[inside] += self.bulge_height_m * 0.5 * (1 + np.cos(np.pi * u[inside]))
        return np.column_stack([x, z])


class CeilingConfig(StrictModel):
    """Experiment ``ceiling`` (paper Sec. 4.5, Fig. 8)."""

    surface: SurfaceConfig = Field(default_factory=SurfaceConfig)
    """The ceiling's shape."""
    N_small: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.004, 0.004, 0.0274]))
    """``N`` of the small-inertia case (kg m^2)."""
    N_big: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.014, 0.014, 0.0274]))
    """``N`` of the big-inertia case (kg m^2)."""
    press_force_N: PositiveFloat = 2.0
    """Upward force the tracker adds to its thrust (a force term in ``u_o``). At the tool's
    0.2 m lever arm it is also a 0.4 N m roll/pitch torque, which the attitude stiffness
    ``K_p`` (2 N m/rad) turns into a tilt the tracker must undo."""
    tracker_K_i_pos: Vector3 = Field(default_factory=lambda: np.array([2.0, 2.0, 0.0]))
    """Integral action of the tracker in this experiment (x, y only: z is pressed), standing
    in for the pilot: the contact torque at the tool's lever arm otherwise leaves a large
    steady position error with the PD tracker."""
    tracker_integral_limit_mps2: PositiveFloat = 5.0
    """Anti-windup bound of this experiment's integral action (m/s^2)."""
    slide_speed_mps: PositiveFloat = 0.12
    """Speed of the slide along ``x`` (m/s)."""
    approach_below_m: PositiveFloat = 0.15
    """The approach starts with the tool tip this far below the ceiling."""
    approach_s: PositiveFloat = 2.0
    """Time of the approach to the ceiling (s)."""
    settle_s: NonNegFloat = 1.5
    """Time pressed in place before and after the slide (s)."""
    margin_m: NonNegFloat = 0.08
    """Sliding stops this far (tool tip) from each end of the ceiling."""
    physics_hz: PositiveFloat = 4000.0
    """Physics rate of this experiment (the contact needs a finer step than free flight)."""
    wrench_source: WrenchSource = "ft_sensor"
    """The wrench the controller uses in this experiment (the paper flew on the sensor); as
    ``sensing.wrench_source``."""
    cross_check: bool = True
    """With the built-in physics, also run both cases in MuJoCo (when it is installed) and
    report the two backends side by side."""
    scan_press_force_N: list[PositiveFloat] = Field(
        default_factory=lambda: [1.0, 4.0], min_length=1)
    """Pressing forces of the scan of conditions (N)."""
    scan_speed_mps: list[PositiveFloat] = Field(
        default_factory=lambda: [0.06, 0.24], min_length=1)
    """Slide speeds of the scan of conditions (m/s)."""
    scan_stiffness_N_per_m: list[PositiveFloat] = Field(
        default_factory=lambda: [2.0e4, 2.0e5], min_length=1)
    """Surface stiffnesses of the scan of conditions (N/m)."""
    scan_cutoff_hz: list[PositiveFloat] = Field(
        default_factory=lambda: [10.0, 60.0], min_length=1)
    """F/T low-pass cut-offs of the scan of conditions (Hz)."""
    scan_K_bar_R_factor: list[PositiveFloat] = Field(
        default_factory=lambda: [0.5, 2.0], min_length=1)
    """One-at-a-time variations around the preset for the scan of conditions."""
    scan_feedforward_time_constant_s: list[
        Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)]] = Field(
        default_factory=lambda: [0.05, 0.1, 0.25])
    """Low-pass time constants (s, roll and pitch) of the contact-torque feed-forward tried
    beside the unfiltered one (built-in physics; empty: none)."""
    seed_spread_runs: Annotated[int, Field(ge=1, le=64)] = 8
    """Both cases also fly with this many seeds (``seed``, ``seed + 1``, ...: the noise of the
    sensors and the state estimate), built-in physics, to show how much the contact loss
    depends on one noise realization (the engines are compared on one seed); 1: not run."""



class VariableImpedanceConfig(StrictModel):
    """Experiment ``variable-impedance``: the ceiling slide with ``N`` switched on contact,
    with and without an energy tank (:mod:`aphi.control.impedance`)."""

    N_free: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.004, 0.004, 0.0274]))
    """``N`` in free flight (the ceiling's small ``N``: agile, but it chatters in contact)."""
    N_contact: SpdMatrix3 = Field(default_factory=lambda: np.diag([0.014, 0.014, 0.0274]))
    """``N`` in contact (the ceiling's big ``N``)."""
    ramp_s: NonNegFloat = 0.05
    """Time of a full blend between the two ``N`` (s)."""
    contact_on_N: PositiveFloat = 1.0
    """Contact is detected above this force (N)."""
    contact_off_N: NonNegFloat = 0.3
    """... and released below this one (N)."""
    tank: EnergyTankConfig = Field(default_factory=lambda: EnergyTankConfig(enabled=True))
    """The tank of the ``switched_tank`` case."""
    starved_initial_J: PositiveFloat = 0.0015
    """Initial level of the ``switched_starved_tank`` case, which harvests nothing: it can
    pay ``starved_initial_J - tank.min_level_J`` of switching in all."""

    @model_validator(mode="before")
    @classmethod
    def _tank_on(cls, data: object) -> object:
        """A ``tank`` table that does not say ``enabled`` keeps this experiment's tank on (its
        default), as if the table only changed the entries it names."""
        if isinstance(data, dict) and isinstance(data.get("tank"), dict) \
                and "enabled" not in data["tank"]:
            data = {**data, "tank": {**data["tank"], "enabled": True}}
        return data

    @model_validator(mode="after")
    def _check(self) -> VariableImpedanceConfig:
        if self.contact_off_N >= self.contact_on_N:
            raise ValueError(f"contact_off_N ({self.contact_off_N:g}) must be below "
                             f"contact_on_N ({self.contact_on_N:g})")
        if not self.tank.min_level_J <= self.starved_initial_J <= self.tank.capacity_J:
            raise ValueError("starved_initial_J must lie between tank.min_level_J and "
                             "tank.capacity_J")
        return self


class FaultsConfig(StrictModel):
    """Experiment ``faults``: a table of faults in hover-push and ceiling."""

    wrench_source: WrenchSource = "ft_sensor"
    """The controller's wrench in these runs (the F/T faults need the F/T sensor)."""
    hover_fault_start_s: NonNegFloat = 0.9
    """Start of each fault in hover-push (the push starts at 1 s)."""
    ceiling_fault_start_s: NonNegFloat = 6.0
    """Start of each fault in the ceiling slide (during the slide)."""
    fault_duration_s: PositiveFloat = 1.0
    """Duration of each F/T fault (s)."""
    saturation_level_N: PositiveFloat = 1.0
    """Force level of the ``saturation`` fault (N)."""
    saturation_level_Nm: PositiveFloat = 0.1
    """Torque level of the ``saturation`` fault (N m)."""
    bias_jump: Vector6 = Field(default_factory=lambda: np.array([1.0, 1.0, 3.0, 0.1, 0.1, 0.0]))
    """Offset of the ``bias_jump`` fault (sensor frame, N and N m)."""
    rotor: Annotated[int, Field(ge=0, le=3)] = 0
    """The rotor of the rotor faults (0-3)."""
    rotor_effectiveness: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.7
    """Effectiveness left to it in the loss-of-effectiveness fault (0-1)."""
    mocap_dropout_s: PositiveFloat = 0.5
    """Length of the motion-capture dropout (s)."""
    recover_band_rad: PositiveFloat = 0.02
    """Recovered once roll and pitch stay within this of the fault-free run (rad)."""
    recover_band_m: PositiveFloat = 0.02
    """... and the position within this (m)."""


class ExperimentsConfig(StrictModel):
    """The experiments' own settings (``aphi run NAME``): what each runs, and the values it
    gives the model where the user did not set them (:mod:`aphi.experiments.settings`)."""

    hover_push: HoverPushConfig = Field(default_factory=HoverPushConfig)
    """Experiment ``hover-push``."""
    estimation: EstimationConfig = Field(default_factory=EstimationConfig)
    """Experiment ``estimation``."""
    ceiling: CeilingConfig = Field(default_factory=CeilingConfig)
    """Experiment ``ceiling``."""
    variable_impedance: VariableImpedanceConfig = Field(
        default_factory=VariableImpedanceConfig)
    """Experiment ``variable-impedance``."""
    faults: FaultsConfig = Field(default_factory=FaultsConfig)
    """Experiment ``faults``."""
    controllers: ControllerComparisonConfig = Field(default_factory=ControllerComparisonConfig)
    """Experiment ``controllers`` (IDA-PBC and INDI compared)."""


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
        configuration: INDI has no energy tank, variable impedance, motor-lag compensation or
        rotor-effectiveness estimation (each is built on IDA-PBC's energy or its input), and
        its filter must lie below the control rate's Nyquist frequency."""
        if self.control.law != "indi":
            return
        ind, rot = self.control.indi, self.vehicle.rotors
        law = "with control.law = 'indi'"
        if self.idapbc.schedule.mode != "fixed":
            raise ValueError(f"idapbc.schedule.mode must be 'fixed' {law}: the variable "
                             "impedance switches IDA-PBC's gains and meters IDA-PBC's energy")
        if self.idapbc.tank.enabled:
            raise ValueError(f"idapbc.tank.enabled must be false {law}: the tank pays for "
                             "IDA-PBC's energy shaping")
        if self.actuator_compensation.method != "none":
            raise ValueError(f"actuator_compensation.method must be 'none' {law}: INDI feeds "
                             "the delivered torque back itself (control.indi."
                             "rotor_speed_source)")
        if self.actuator_compensation.effectiveness_estimation:
            raise ValueError("actuator_compensation.effectiveness_estimation must be false "
                             f"{law}: it separates the observer's residual from IDA-PBC's "
                             "input")
        if rot.enabled and ind.rotor_speed_source == "telemetry" and not rot.telemetry.enabled:
            raise ValueError("control.indi.rotor_speed_source = 'telemetry' needs "
                             "vehicle.rotors.telemetry.enabled = true")
        nyq = 0.5 * self.rates.control_hz
        if ind.filter_cutoff_hz >= nyq:
            raise ValueError(f"control.indi.filter_cutoff_hz ({ind.filter_cutoff_hz:g}) must be "
                             f"below the control rate's Nyquist frequency ({nyq:g} Hz)")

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
