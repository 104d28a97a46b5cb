"""Compiled-loop containers: the parameters and the state.

``SimParams`` holds one record per component (each defined next to its kernels:
:class:`~aphi.model.plant.Body`, :class:`~aphi.control.idapbc.Controller`, ...); for a batch
every field has a leading vehicle axis (built from validated configs by
:mod:`aphi.sim.simulator`), and :func:`~aphi.sim.views.vehicle_at` takes vehicle ``i``'s
records out of it once per loop call: the same classes, holding views. ``SimState`` is the
state, declared once with each field's per-vehicle shape and dtype:
:func:`~aphi.sim.views.state_at` gives one vehicle's views (its scalars as length-1 arrays),
:func:`~aphi._records.allocate` the zero-filled batch. The view functions are generated from these
declarations (:mod:`aphi._codegen`).
"""

# aphi-kernel-constants: the compiled loop reads this module's constants (the cache's digest)

from __future__ import annotations

from enum import IntEnum
from typing import Annotated, Any, NamedTuple

import numpy as np
from numba import njit

from aphi._records import Field
from aphi.control.actuator_compensation import FDI_WIDTH, Compensation
from aphi.control.idapbc import Controller
from aphi.control.impedance import IMP_WIDTH, Impedance
from aphi.control.tracker import Tracker
from aphi.model.plant import Body
from aphi.model.rotors import Rotors, Telemetry
from aphi.sensing.ft_health import FTH_WIDTH, FtHealth
from aphi.sensing.ft_pipeline import FTP_WIDTH, FtPipelineParams
from aphi.sensing.ft_sensor import FtSensorParams
from aphi.sensing.imu_mocap import Imu, Mocap
from aphi.sensing.noise import N_STREAMS, Noise
from aphi.sensing.observers import ObserverParams
from aphi.sensing.ukf import MEAS_WIDTH, UKF_NE, UKF_NX, UkfParams
from aphi.sim.contact import Contact
from aphi.sim.disturbances import Schedule
from aphi.sim.law_table import CONTROL_LAWS, LAW_IDAPBC, LAW_WIDTH, ControlLaw, Laws
from aphi.sim.reference import Waypoints

__all__ = [
    "CONTROL_LAWS",
    "LAW_IDAPBC",
    "NXS",
    "STATUS_ESTIMATOR",
    "STATUS_NONFINITE",
    "STATUS_OK",
    "STATUS_SINGULAR",
    "WRENCH_SOURCES",
    "ControlLaw",
    "EnergyMonitor",
    "Held",
    "LoopParams",
    "Plant",
    "SimParams",
    "SimState",
    "Status",
    "WrenchSource",
    "energy_monitor",
    "vehicle_plant",
]

NXS = 20
"""Integrated state: plant (12), energy supplied, dissipated, |supplied| (J), rotor speeds (4,
rad/s; constant when the actuator model is off), energy through the actuator port (J: what the
rotors' deviation from the IDA-PBC input adds to ``H_d``; 0 without the actuator model)."""


class Status(IntEnum):
    """How a vehicle's run stands (``SimState.status``; the kernels compare plain ints, the
    ``STATUS_*`` constants)."""

    OK = 0
    SINGULAR = 1
    """The attitude reached the Euler singularity."""
    NONFINITE = 2
    """A state or input became non-finite."""
    ESTIMATOR = 3
    """The state estimate diverged."""


class WrenchSource(IntEnum):
    """What feeds the controller's wrench (``sensing.wrench_source``, by its lower-case
    name)."""

    TRUE = 0
    FT_SENSOR = 1
    OBSERVER = 2
    MOMENTUM_OBSERVER = 3


STATUS_OK, STATUS_SINGULAR, STATUS_NONFINITE, STATUS_ESTIMATOR = (int(s) for s in Status)
WS_TRUE, WS_FT, WS_OBSERVER, WS_MOMENTUM = (int(s) for s in WrenchSource)
WRENCH_SOURCES = {s.name.lower(): int(s) for s in WrenchSource}


class LoopParams(NamedTuple):
    """Timing and switches of the loop (one vehicle; a batch has a leading vehicle axis)."""

    dt: float           # control period (s)
    n_sub: int          # int: physics steps per control period
    log_every: int      # int: log one control step in this many
    wrench_source: int  # int: WS_*
    est: int            # int: the state is the UKF's estimate
    law: int            # int: the controller, LAW_* (ControlLaw, aphi.sim.law_table)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> LoopParams:
        """The rates, the wrench and state sources and the law of ``cfg``; the scenario's
        logging interval."""
        sens = cfg.sensing
        return LoopParams(1.0 / cfg.rates.control_hz, cfg.rates.substeps,
                          int(scenario.log_every), WRENCH_SOURCES[sens.wrench_source],
                          int(sens.state_source == "estimated"), CONTROL_LAWS[cfg.control.law])


class EnergyMonitor(NamedTuple):
    """What the energy monitor needs of the target (28) (:mod:`aphi.model.port_hamiltonian`):
    ``H_d``'s apparent mass and rotational inertia and the damping it dissipates through,
    evaluated along the true motion. For one vehicle, views of the controller's (scheduled)
    gains (:func:`vehicle_plant`)."""

    m_d: float            # kg
    N: np.ndarray         # (3, 3) kg m^2
    K_bar_R: np.ndarray   # (3, 3) N m s
    k_bar_T: float        # N s/m


class Plant(NamedTuple):
    """What the physics integrates (:mod:`aphi.sim.integrator`): the rigid body, the scheduled
    wrenches, the tool-tip contact and the rotors, and the energy monitor along the motion."""

    body: Body
    mon: EnergyMonitor
    sched: Schedule
    contact: Contact
    rotors: Rotors


class Held(NamedTuple):
    """The inputs held over a control period (zero-order hold)."""

    u: np.ndarray          # (4,) plant input [u_t (N), u_r body (N m)]
    u_o: np.ndarray        # (4,) high-level input (the port of Proposition 2)
    omega_cmd: np.ndarray  # (4,) rotor speed commands (rad/s)


class SimParams(NamedTuple):
    """Every component's record: for a batch with a leading vehicle axis on each field, for one
    vehicle (:func:`~aphi.sim.views.vehicle_at`) views into it."""

    loop: LoopParams
    body: Body              # the plant
    ctrl: Controller        # IDA-PBC and the controller's model of the vehicle
    trk: Tracker
    ref: Waypoints
    sched: Schedule
    contact: Contact
    rotors: Rotors
    telem: Telemetry
    comp: Compensation
    noise: Noise
    ft: FtSensorParams
    ftp: FtPipelineParams
    obs: ObserverParams
    imu: Imu
    mocap: Mocap
    ukf: UkfParams
    imp: Impedance          # variable impedance and energy tank
    fth: FtHealth           # injected F/T faults and the sensor's health monitor
    laws: Laws              # the other control laws' records (aphi.control.laws)


SCHEDULED = ("ctrl", ("N", "N_inv", "K_bar_R", "K_R"))
"""The controller's gains the variable impedance schedules (:mod:`aphi.control.impedance`):
held in the state (``SimState.gains``), so nothing in the loop writes a parameter."""


class SimState(NamedTuple):
    """The loop's state: for a batch each field has a leading vehicle axis before the shape
    its :class:`~aphi._records.Field` declares; for one vehicle
    (:func:`~aphi.sim.views.state_at`) views, a scalar as a ``(1,)`` view. Zero at the start
    unless :func:`~aphi.sim.build.build_state` says otherwise."""

    x: Annotated[np.ndarray, Field((NXS,))]             # plant state + energy integrals
    u: Annotated[np.ndarray, Field((4,))]               # held plant input [u_t, u_r body]
    comps: Annotated[np.ndarray, Field((5, 4))]         # held IDA-PBC components
    eta_star: Annotated[np.ndarray, Field((3,))]        # held attitude set point
    u_o: Annotated[np.ndarray, Field((4,))]             # held high-level input
    w_ref: Annotated[np.ndarray, Field()]               # work on H_d by set-point changes (J)
    k: Annotated[np.ndarray, Field((), "i8")]           # next control step
    status: Annotated[np.ndarray, Field((), "i8")]      # STATUS_*
    trk_int: Annotated[np.ndarray, Field((3,))]         # integral of the position error (m s)
    trk_ff: Annotated[np.ndarray, Field((3,))]          # low-passed measured torque (N m)
    omega_cmd: Annotated[np.ndarray, Field((4,))]       # held rotor speed commands (rad/s)
    sat: Annotated[np.ndarray, Field((), "i8")]         # last saturation flag of the allocation
    rng: Annotated[np.ndarray, Field((N_STREAMS,), "u8")]  # noise streams
    q_meas: Annotated[np.ndarray, Field((6,))]          # state the controller saw last step
    qd_meas: Annotated[np.ndarray, Field((6,))]
    ft_bias: Annotated[np.ndarray, Field((6,))]         # drifting sensor offset (sensor frame)
    ft_meas: Annotated[np.ndarray, Field((6,))]         # last raw sample (sensor frame)
    ftp: Annotated[np.ndarray, Field((FTP_WIDTH,))]     # pipeline state
    ft_z: Annotated[np.ndarray, Field(("S", 2, 6))]     # low-pass state (S sections)
    obs_wq: Annotated[np.ndarray, Field((6,))]          # Lyapunov observer, generalized coords
    obs_w: Annotated[np.ndarray, Field((6,))]           # its estimate [f world, tau body]
    mom_w: Annotated[np.ndarray, Field((6,))]           # momentum observer estimate
    imu_bias: Annotated[np.ndarray, Field((6,))]        # true IMU biases [b_a, b_g] (body)
    imu: Annotated[np.ndarray, Field((6,))]             # last IMU sample [a_m, w_m]
    imu_v_prev: Annotated[np.ndarray, Field((3,))]      # world velocity last control instant
    imu_w_int: Annotated[np.ndarray, Field((3,))]       # body rate integral over the period
    mocap_next: Annotated[np.ndarray, Field()]          # time of the next capture (s)
    ukf_x: Annotated[np.ndarray, Field(("B", UKF_NX))]  # posterior ring buffer (slot k % B)
    ukf_P: Annotated[np.ndarray, Field(("B", UKF_NE, UKF_NE))]  # its covariance
    ukf_imu: Annotated[np.ndarray, Field(("B", 6))]     # IMU sample propagated into each slot
    ukf_meas: Annotated[np.ndarray, Field(("B", MEAS_WIDTH))]  # pose at each slot [p, q, flag]
    est_nis: Annotated[np.ndarray, Field()]             # NIS of the last fused pose (NaN: none)
    est_fused_t: Annotated[np.ndarray, Field()]         # capture time of the last fused pose
    omega_des: Annotated[np.ndarray, Field((4,))]       # rotor speeds of the IDA-PBC input
    omega_hat: Annotated[np.ndarray, Field((4,))]       # the controller's motor model (rad/s)
    telem_buf: Annotated[np.ndarray, Field(("L", 4))]   # true rotor speeds, last L steps
    telem_meas: Annotated[np.ndarray, Field((4,))]      # the latest telemetry reading (rad/s)
    w_prev: Annotated[np.ndarray, Field((6,))]          # controller's wrench, previous step
    w_rate: Annotated[np.ndarray, Field((6,))]          # its (low-passed) slope
    rotor_fb: Annotated[np.ndarray, Field((4,))]        # speeds the compensation used last
    imp: Annotated[np.ndarray, Field((IMP_WIDTH,))]     # impedance blend, contact, tank
    fth: Annotated[np.ndarray, Field((FTH_WIDTH,))]     # F/T health monitor
    fdi: Annotated[np.ndarray, Field((FDI_WIDTH,))]     # rotor effectiveness estimate
    alloc: Annotated[np.ndarray, Field((2, 4, 4))]      # A diag(e_hat) and its inverse
    law: Annotated[np.ndarray, Field((LAW_WIDTH,))]     # the flown law's state (INDI's)
    gains: Annotated[np.ndarray, Field((4, 3, 3), holds=SCHEDULED)]  # the scheduled gains


@njit(cache=True, _nrt=False, inline="always")
def vehicle_plant(V: SimParams) -> Plant:
    """The physics of vehicle ``V`` (:func:`~aphi.sim.views.vehicle_at`): its records, with
    the energy monitor viewing the controller's target gains (scheduled ones included)."""
    return Plant(V.body, energy_monitor(V.ctrl), V.sched, V.contact, V.rotors)


@njit(cache=True, _nrt=False, inline="always")
def energy_monitor(c: Controller) -> EnergyMonitor:
    """The energy monitor of the controller ``c``'s target (views of its gains)."""
    return EnergyMonitor(c.m_d, c.N, c.K_bar_R, c.k_bar_T)
