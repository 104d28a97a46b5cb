"""Compiled-loop containers: the parameters and the state of a batch of vehicles.

``SimParams`` is the batch: one record per component (each defined next to its kernels:
:class:`~aphi.model.plant.Body`, :class:`~aphi.control.idapbc.Controller`, ...) with a
leading vehicle axis on every field, built from validated configs by
:mod:`aphi.sim.simulator`. :func:`vehicle_at` takes vehicle ``i``'s records out of it once
per loop call (views), and the kernels take only the records they use. ``SimState`` is the
batch state (every field with a leading vehicle axis); :func:`state_at` gives one vehicle's
views, with its scalars as length-1 arrays.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi.control.actuator_compensation import Compensation, compensation_at
from aphi.control.idapbc import Controller, controller_at
from aphi.control.impedance import Impedance, impedance_at
from aphi.control.indi import Indi, indi_at
from aphi.control.tracker import Tracker, tracker_at
from aphi.model.plant import Body, body_at
from aphi.model.rotors import Rotors, Telemetry, rotors_at, telemetry_at
from aphi.sensing.ft_health import FtHealth, ft_health_at
from aphi.sensing.ft_pipeline import FtPipelineParams, ft_pipeline_at
from aphi.sensing.ft_sensor import FtSensorParams, ft_sensor_at
from aphi.sensing.imu_mocap import Imu, Mocap, imu_at, mocap_at
from aphi.sensing.noise import Noise, noise_at
from aphi.sensing.observers import ObserverParams, observer_at
from aphi.sensing.ukf import UkfParams, ukf_at
from aphi.sim.contact import Contact, contact_at
from aphi.sim.disturbances import Schedule, schedule_at
from aphi.sim.reference import Waypoints, waypoints_at

__all__ = [
    "NXS",
    "STATUS_ESTIMATOR",
    "STATUS_NONFINITE",
    "STATUS_OK",
    "STATUS_SINGULAR",
    "WRENCH_SOURCES",
    "LoopParams",
    "SimParams",
    "SimState",
    "Status",
    "VehicleParams",
    "VehicleState",
    "WrenchSource",
    "loop_at",
    "state_at",
    "vehicle_at",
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

    dt: Any             # control period (s)
    n_sub: Any          # int: physics steps per control period
    log_every: Any      # int: log one control step in this many
    wrench_source: Any  # int: WS_*
    est: Any            # int: the state is the UKF's estimate


@njit(cache=True)
def loop_at(b: Any, i: int) -> LoopParams:
    return LoopParams(b.dt[i], b.n_sub[i], b.log_every[i], b.wrench_source[i], b.est[i])


class SimParams(NamedTuple):
    """The batch: every component's record with a leading vehicle axis."""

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
    indi: Indi              # the controller switch (control.law) and INDI's filter


class VehicleParams(NamedTuple):
    """One vehicle's records (the fields of :class:`SimParams`)."""

    loop: LoopParams
    body: Body
    ctrl: Controller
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
    imp: Impedance
    fth: FtHealth
    indi: Indi


@njit(cache=True)
def vehicle_at(P: SimParams, i: int) -> VehicleParams:
    """Vehicle ``i``'s records (views into the batch)."""
    return VehicleParams(
        loop_at(P.loop, i), body_at(P.body, i), controller_at(P.ctrl, i), tracker_at(P.trk, i),
        waypoints_at(P.ref, i), schedule_at(P.sched, i), contact_at(P.contact, i),
        rotors_at(P.rotors, i), telemetry_at(P.telem, i), compensation_at(P.comp, i),
        noise_at(P.noise, i), ft_sensor_at(P.ft, i), ft_pipeline_at(P.ftp, i),
        observer_at(P.obs, i), imu_at(P.imu, i), mocap_at(P.mocap, i), ukf_at(P.ukf, i),
        impedance_at(P.imp, i), ft_health_at(P.fth, i), indi_at(P.indi, i))


class SimState(NamedTuple):
    x: np.ndarray          # (n, NXS) plant state + energy integrals
    u: np.ndarray          # (n, 4) held plant input [u_t, u_r body]
    comps: np.ndarray      # (n, 5, 4) held IDA-PBC components
    eta_star: np.ndarray   # (n, 3) held attitude set point
    u_o: np.ndarray        # (n, 4) held high-level input
    w_ref: np.ndarray      # (n,) work done on H_d by set-point changes (J)
    k: np.ndarray          # (n,) int64 next control step
    status: np.ndarray     # (n,) int64 STATUS_*
    trk_int: np.ndarray    # (n, 3) integral of the position error (m s)
    trk_ff: np.ndarray     # (n, 3) low-passed measured torque of the feed-forward (N m)
    omega_cmd: np.ndarray  # (n, 4) held rotor speed commands (rad/s)
    sat: np.ndarray        # (n,) int64 last saturation flag of the allocation
    rng: np.ndarray        # (n, N_STREAMS) uint64 noise streams
    q_meas: np.ndarray     # (n, 6) state the controller saw at the last control step
    qd_meas: np.ndarray    # (n, 6)
    ft_bias: np.ndarray    # (n, 6) drifting sensor offset (sensor frame)
    ft_meas: np.ndarray    # (n, 6) last raw sample (sensor frame)
    ftp: np.ndarray        # (n, FTP_WIDTH) pipeline state
    ft_z: np.ndarray       # (n, S, 2, 6) low-pass state
    obs_wq: np.ndarray     # (n, 6) Lyapunov observer, generalized coordinates
    obs_w: np.ndarray      # (n, 6) Lyapunov observer estimate [f world, tau body]
    mom_w: np.ndarray      # (n, 6) momentum observer estimate
    imu_bias: np.ndarray   # (n, 6) true IMU biases [b_a, b_g] (body)
    imu: np.ndarray        # (n, 6) last IMU sample [a_m, w_m]
    imu_v_prev: np.ndarray  # (n, 3) world velocity at the previous control instant (m/s)
    imu_w_int: np.ndarray  # (n, 3) integral of the body rate over the current period (rad)
    mocap_next: np.ndarray  # (n,) time of the next capture (s)
    ukf_x: np.ndarray      # (n, B, 16) filter posterior ring buffer (slot k % B)
    ukf_P: np.ndarray      # (n, B, 15, 15) its covariance
    ukf_imu: np.ndarray    # (n, B, 6) IMU sample that propagated into each slot
    ukf_meas: np.ndarray   # (n, B, 8) pose captured at each slot [p, q, flag]
    est_nis: np.ndarray    # (n,) NIS of the pose fused at the last step (NaN: none)
    est_fused_t: np.ndarray  # (n,) capture time of the last fused pose (s)
    omega_des: np.ndarray  # (n, 4) rotor speeds that produce the IDA-PBC input (rad/s)
    omega_hat: np.ndarray  # (n, 4) the controller's motor model (rad/s)
    telem_buf: np.ndarray  # (n, L, 4) true rotor speeds of the last L control steps
    telem_meas: np.ndarray  # (n, 4) the latest telemetry reading (rad/s)
    w_prev: np.ndarray     # (n, 6) the controller's wrench at the previous control step
    w_rate: np.ndarray     # (n, 6) its (low-passed) slope
    rotor_fb: np.ndarray   # (n, 4) the rotor speeds the compensation used last (rad/s)
    imp: np.ndarray        # (n, IMP_WIDTH) impedance blend, contact flag and tank
    fth: np.ndarray        # (n, FTH_WIDTH) F/T health monitor
    fdi: np.ndarray        # (n, FDI_WIDTH) rotor effectiveness estimate
    alloc: np.ndarray      # (n, 2, 4, 4) the controller's A diag(e_hat) and its inverse
    indi: np.ndarray       # (n, INDI_WIDTH) INDI's filters and held torque


class VehicleState(NamedTuple):
    """One vehicle's state (views into :class:`SimState`; its scalars as (1,) arrays)."""

    x: np.ndarray
    u: np.ndarray
    comps: np.ndarray
    eta_star: np.ndarray
    u_o: np.ndarray
    w_ref: np.ndarray
    k: np.ndarray
    status: np.ndarray
    trk_int: np.ndarray
    trk_ff: np.ndarray
    omega_cmd: np.ndarray
    sat: np.ndarray
    rng: np.ndarray
    q_meas: np.ndarray
    qd_meas: np.ndarray
    ft_bias: np.ndarray
    ft_meas: np.ndarray
    ftp: np.ndarray
    ft_z: np.ndarray
    obs_wq: np.ndarray
    obs_w: np.ndarray
    mom_w: np.ndarray
    imu_bias: np.ndarray
    imu: np.ndarray
    imu_v_prev: np.ndarray
    imu_w_int: np.ndarray
    mocap_next: np.ndarray
    ukf_x: np.ndarray
    ukf_P: np.ndarray
    ukf_imu: np.ndarray
    ukf_meas: np.ndarray
    est_nis: np.ndarray
    est_fused_t: np.ndarray
    omega_des: np.ndarray
    omega_hat: np.ndarray
    telem_buf: np.ndarray
    telem_meas: np.ndarray
    w_prev: np.ndarray
    w_rate: np.ndarray
    rotor_fb: np.ndarray
    imp: np.ndarray
    fth: np.ndarray
    fdi: np.ndarray
    alloc: np.ndarray
    indi: np.ndarray


@njit(cache=True)
def state_at(S: SimState, i: int) -> VehicleState:
    """Vehicle ``i``'s state (views; write through them)."""
    j = slice(i, i + 1)
    return VehicleState(
        S.x[i], S.u[i], S.comps[i], S.eta_star[i], S.u_o[i], S.w_ref[j], S.k[j], S.status[j],
        S.trk_int[i], S.trk_ff[i], S.omega_cmd[i], S.sat[j], S.rng[i], S.q_meas[i], S.qd_meas[i],
        S.ft_bias[i], S.ft_meas[i], S.ftp[i], S.ft_z[i], S.obs_wq[i], S.obs_w[i], S.mom_w[i],
        S.imu_bias[i], S.imu[i], S.imu_v_prev[i], S.imu_w_int[i], S.mocap_next[j], S.ukf_x[i],
        S.ukf_P[i], S.ukf_imu[i], S.ukf_meas[i], S.est_nis[j], S.est_fused_t[j],
        S.omega_des[i], S.omega_hat[i], S.telem_buf[i], S.telem_meas[i], S.w_prev[i],
        S.w_rate[i], S.rotor_fb[i], S.imp[i], S.fth[i],
        S.fdi[i], S.alloc[i], S.indi[i])
