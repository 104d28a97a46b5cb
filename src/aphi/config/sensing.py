"""The sensing configuration (``[sensing]``): measurement noise, the F/T sensor and its
pipeline, the wrench observers, the IMU, motion capture and the UKF, F/T faults and the
fallback, and the signal sources of the controller."""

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
    NonNegFloat,
    PositiveFloat,
    StateSource,
    StrictModel,
    Vector3,
    Vector6,
    WrenchSource,
    nonnegative_vector,
)

__all__ = [
    "FtFallbackConfig",
    "FtFaultConfig",
    "FtPipelineConfig",
    "FtSensorConfig",
    "ImuConfig",
    "MocapConfig",
    "NoiseConfig",
    "ObserverConfig",
    "SensingConfig",
    "UkfConfig",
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
        return nonnegative_vector(getattr(info, "field_name", "noise"), v)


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
        return nonnegative_vector(getattr(info, "field_name", "level"), v)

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

    def feeds(self, source: str, scenario_sensing: str) -> bool:
        """Whether a run builds the wrench source ``source`` (``ft_sensor``, ``observer``,
        ``momentum_observer``): the one the controller uses, or every one when the scenario
        asks for all of them (``Scenario.sensing == "all"``, the estimation experiment).

        Parameters
        ----------
        source : str
            A value of ``wrench_source``.
        scenario_sensing : str
            The scenario's ``sensing`` (``"configured"`` or ``"all"``).
        """
        return scenario_sensing == "all" or self.wrench_source == source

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
