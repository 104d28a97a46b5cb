"""The experiments' own settings (``[experiments.*]``): what each experiment of
:mod:`aphi.experiments` runs, and the values it gives the model where the user did not set
them (:mod:`aphi.experiments.settings`).

They live in the configuration's layer, not in :mod:`aphi.experiments`, because the root of
the configuration (:class:`~aphi.config.models.AphiConfig`) holds them and the physics layers
import the configuration: a settings class defined among the experiments would make the
configuration import the layer built on the physics."""

from __future__ import annotations

import functools
from typing import Annotated

import numpy as np
from pydantic import (
    Field,
    field_validator,
    model_validator,
)

from aphi.config.control import (
    COMPENSATION_METHODS,
    CompensationMethod,
    EnergyTankConfig,
)
from aphi.config.simulation import WrenchProfileConfig
from aphi.config.types import (
    FiniteFloat,
    NonNegFloat,
    PositiveFloat,
    SpdMatrix3,
    StrictModel,
    Vector3,
    Vector6,
    WrenchSource,
    nonnegative_vector,
)

__all__ = [
    "CeilingConfig",
    "ControllerComparisonConfig",
    "EstimationConfig",
    "ExperimentsConfig",
    "FaultsConfig",
    "HoverPushConfig",
    "SurfaceConfig",
    "VariableImpedanceConfig",
]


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
        return nonnegative_vector(getattr(info, "field_name", "noise"), v)

    @model_validator(mode="after")
    def _fits(self) -> EstimationConfig:
        end = self.first_push_s + 5 * self.period_s + 2 * self.ramp_s + self.hold_s
        if end > self.duration_s:
            raise ValueError(f"the push sequence ends at {end:.2f} s, after duration_s "
                             f"({self.duration_s} s)")
        return self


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
        """The profile table ``(n, 2)``: ``[x (m), z_c (m)]``, a fresh array (computed once for
        each set of the surface's settings: a design's runs ask for it several times each)."""
        table = None if self.table is None else tuple(tuple(r) for r in self.table)
        return _profile(table, self.z_m, self.x_start_m, self.length_m, self.dent_center_m,
                        self.dent_width_m, self.dent_depth_m, self.dent_edge_m,
                        self.bulge_center_m, self.bulge_width_m, self.bulge_height_m,
                        self.resolution_m).copy()


@functools.lru_cache(maxsize=64)
def _profile(table: tuple[tuple[float, ...], ...] | None, z_m: float, x_start_m: float,
             length_m: float, dent_center_m: float, dent_width_m: float, dent_depth_m: float,
             dent_edge_m: float, bulge_center_m: float, bulge_width_m: float,
             bulge_height_m: float, resolution_m: float) -> np.ndarray:
    """:meth:`SurfaceConfig.profile` of these settings (cached: do not change the result)."""
    if table is not None:
        return np.asarray(table, dtype=float)
    x = np.arange(x_start_m, x_start_m + length_m + 1e-12, resolution_m)
    z = np.full_like(x, z_m)
    if dent_width_m > 0 and dent_depth_m > 0:
        a = np.abs(x - dent_center_m)
        half, e = dent_width_m / 2, dent_edge_m
        w = np.clip((half - a) / e, 0.0, 1.0)          # 0 outside, 1 inside, ramp on edges
        z -= dent_depth_m * 0.5 * (1 - np.cos(np.pi * w))
    if bulge_width_m > 0 and bulge_height_m > 0:
        u = (x - bulge_center_m) / (bulge_width_m / 2)
        inside = np.abs(u) < 1
        z[inside] += bulge_height_m * 0.5 * (1 + np.cos(np.pi * u[inside]))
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
