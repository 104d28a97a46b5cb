"""Stages 1-2 of a control step: what the controller sees.

The state the controller sees (:func:`measure_state`: the true state with the measurement
noise and attitude bias, or the UKF's estimate from an IMU sample and the motion-capture
poses due), the F/T sensor's samples and pipeline (:func:`ft_process_sample`, also between
control instants), and the IMU's integral of the body rate over a period
(:func:`accumulate_body_rate`, called after each physics step by every backend)."""


from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi.model.frames import (
    attitude_is_regular,
    euler_rate_matrix,
    quat_exp,
    quat_from_euler,
    quat_mul,
    quat_rotation,
    rotation_zyx,
)
from aphi.sensing.ft_health import (
    FtHealth,
    ft_health_sample,
    ft_inject,
)
from aphi.sensing.ft_pipeline import (
    FtPipelineParams,
    ft_pipeline_step,
)
from aphi.sensing.ft_sensor import BodyMotion, FtSensorParams, ft_sensor_measure
from aphi.sensing.imu_mocap import imu_measure, mocap_dropped, mocap_measure
from aphi.sensing.noise import (
    STREAM_STATE,
    add_noise,
)
from aphi.sensing.ukf import X_Q, UkfBuffers, estimate_to_state, ukf_step
from aphi.sim.integrator import true_derivative
from aphi.sim.params import (
    STATUS_ESTIMATOR,
    STATUS_SINGULAR,
    Held,
    Plant,
    SimParams,
    SimState,
    vehicle_plant,
)
from aphi.sim.scratch import LoopScratch

__all__ = ["FtPipelineIo", "FtSensorIo", "accumulate_body_rate", "ft_pipeline_sample",
           "ft_process_sample", "ft_sample", "ft_sensor_sample", "measure_state"]


class FtSensorIo(NamedTuple):
    """What one F/T sample reads and writes of a vehicle's state: the drifting offset, the
    noise streams and the raw sample (sensor frame)."""

    bias: np.ndarray  # (6,)
    rng: np.ndarray   # (N_STREAMS,) uint64
    raw: np.ndarray   # (6,)


class FtPipelineIo(NamedTuple):
    """What the pipeline and the health monitor read and write of a vehicle's state."""

    raw: np.ndarray   # (6,) the raw sample, sensor frame (faults applied in place)
    z: np.ndarray     # (S, 2, 6) the low-pass's state
    ftp: np.ndarray   # (FTP_WIDTH,) the pipeline's state
    fth: np.ndarray   # (FTH_WIDTH,) the monitor's state


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def ft_sensor_sample(plant: Plant, held: Held, ft: FtSensorParams, io: FtSensorIo, t: float,
                     x: np.ndarray, R: np.ndarray, work: np.ndarray) -> tuple[bool, bool]:
    """One raw F/T sample ``io.raw`` of the true state ``x`` at time ``t``: the wrench at
    the tip (and, for a tool with mass, the accelerations) through the sensor ``ft``;
    returns ``(saturated, in_contact)``."""
    deriv = work[0]
    wt = work[5, :6]
    tmp = work[6:16, :6]
    true_derivative(plant, t, x, held, wt, deriv, R, tmp)
    w_tip = work[3, :6]
    for j in range(6):
        w_tip[j] = tmp[6, j]
    sat = ft_sensor_measure(ft, BodyMotion(R, deriv[3:6], x[9:12], deriv[9:12]), plant.body.g,
                            w_tip, io.bias, io.rng, io.raw, work[4, :6])
    in_contact = False
    for j in range(6):
        if w_tip[j] != 0.0:
            in_contact = True
    return sat, in_contact


@njit(cache=True, _nrt=False)
def ft_pipeline_sample(h: FtHealth, f: FtPipelineParams, dt: float, t: float,
                       saturated: bool, in_contact: bool, R_meas: np.ndarray, io: FtPipelineIo
                       ) -> None:
    """One raw F/T sample ``io.raw`` of any physics backend: the injected faults of ``h``
    (:mod:`aphi.sensing.ft_health`), the pipeline ``f`` (unless the sample dropped out) and
    the health monitor's streaks over the sample period ``dt`` (s)."""
    delivered, sat_fault = ft_inject(h, t, io.raw, io.fth)
    sat = saturated or sat_fault
    if delivered:
        ft_pipeline_step(f, io.raw, sat, in_contact, R_meas, io.z, io.ftp)
    ft_health_sample(h, io.fth, io.raw, sat, delivered, dt)


# The two entry points take the vehicle's records and state and are inlined into the loop:
# a call that takes them copies every record (some 180 arrays) at each F/T sample, which cost
# the interaction loop about 10 % (benchmarks/speed_guard.py); the kernels they call take only
# what they use.


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def ft_sample(V: SimParams, st: SimState, t: float, x: np.ndarray, R: np.ndarray,
              R_meas: np.ndarray, work: np.ndarray) -> None:
    """Take one F/T sample of the true state at time ``t`` and run the pipeline on it (a
    call from the loop's two places, compiled once; no Python entry point)."""
    sat, in_contact = ft_sensor_sample(vehicle_plant(V), Held(st.u, st.u_o, st.omega_cmd),
                                       V.ft, FtSensorIo(st.ft_bias, st.rng, st.ft_meas), t, x,
                                       R, work)
    ft_process_sample(V, st, t, sat, in_contact, R_meas)


@njit(cache=True, _nrt=False, inline="always")
def ft_process_sample(V: SimParams, st: SimState, t: float, saturated: bool,
                      in_contact: bool, R_meas: np.ndarray) -> None:
    """One raw F/T sample ``st.ft_meas`` of any physics backend through the faults, the
    pipeline and the health monitor (:func:`ft_pipeline_sample`)."""
    ft_pipeline_sample(V.fth, V.ftp, V.ft.dt, t, saturated, in_contact, R_meas,
                       FtPipelineIo(st.ft_meas, st.ft_z, st.ftp, st.fth))


@njit(cache=True, _nrt=False, inline="always")
def accumulate_body_rate(st: SimState, omega_before: np.ndarray,
                         omega_after: np.ndarray, h: float) -> None:
    """Add one physics step (``h`` s) of the body rate to the IMU's integral over the
    current sample period (trapezoid); every physics backend calls it after each step."""
    for j in range(3):
        st.imu_w_int[j] += 0.5 * h * (omega_before[j] + omega_after[j])



@njit(cache=True, _nrt=False, inline="always")
def _imu_sample(V: SimParams, st: SimState, k: int, x: np.ndarray,
                sc: LoopScratch) -> None:
    """The IMU reading at control step ``k``: the mean body rate and the mean specific force
    over the sample period that ends now (an anti-aliased IMU; a point sample of a stiff
    contact aliases), ``a = (v_k - v_(k-1)) / dt`` rotated with the mid-period attitude.
    At ``k = 0`` (no period yet) the instantaneous rate and a zero acceleration."""
    dt = V.loop.dt
    w_avg = sc.w_tmp[0:3]
    a_avg = sc.w_tmp[3:6]
    for j in range(3):
        if k > 0:
            w_avg[j] = st.imu_w_int[j] / dt
            a_avg[j] = (x[3 + j] - st.imu_v_prev[j]) / dt
        else:
            w_avg[j] = x[9 + j]
            a_avg[j] = 0.0
        st.imu_w_int[j] = 0.0
        st.imu_v_prev[j] = x[3 + j]
    # mid-period attitude: q_k Exp(-w_avg dt / 2)
    q4 = sc.x_true
    quat_from_euler(x[6:9], q4[0:4])
    for j in range(3):
        q4[8 + j] = -0.5 * dt * w_avg[j]
    quat_exp(q4[8:11], q4[4:8])
    quat_mul(q4[0:4], q4[4:8], q4[12:16])
    quat_rotation(q4[12:16], sc.T_est)
    imu_measure(V.imu, sc.T_est, a_avg, w_avg, st.imu_bias, st.rng, st.imu)


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _estimate_state(V: SimParams, st: SimState, k: int, t: float, x: np.ndarray,
                    sc: LoopScratch) -> int:
    """IMU sample of the true motion, motion-capture capture and one UKF step at control
    step ``k``; writes the controller's state ``qm = [p, eta]``, ``qdm = [v, eta_dot]`` and
    ``omega_hat`` from the estimate. Returns a STATUS_* code. A call, not inlined (it runs
    with the estimator only; inlined it made the loop larger to compile), without a Python
    entry point."""
    dt = V.loop.dt
    imu = st.imu
    _imu_sample(V, st, k, x, sc)
    B = st.ukf_x.shape[0]
    slot = st.ukf_meas[k % B]
    slot[7] = 0.0
    mc = V.mocap
    if t + 1e-9 >= st.mocap_next[0]:
        st.mocap_next[0] += mc.period
        if not mocap_dropped(t, mc.windows, mc.n_windows, mc.p_drop, st.rng):
            q_true = sc.x_true[X_Q:X_Q + 4]
            quat_from_euler(x[6:9], q_true)
            mocap_measure(x[0:3], q_true, mc.pos_std, mc.att_std, st.rng, sc.ftwork[0, :7],
                          slot)
            slot[7] = 1.0
    lat = mc.latency
    uk = V.ukf
    nis = ukf_step(uk, UkfBuffers(st.ukf_x, st.ukf_P, st.ukf_imu, st.ukf_meas), k, lat, imu,
                   sc.ukf_ws)
    st.est_nis[0] = nis
    if nis < 0.0:
        return STATUS_ESTIMATOR
    if np.isfinite(nis):
        st.est_fused_t[0] = (k - lat) * dt
    if not estimate_to_state(st.ukf_x[k % B], imu[3:6], sc.T_est, sc.qm, sc.qdm,
                             sc.omega_hat):
        return STATUS_SINGULAR
    for j in range(6):
        if not (np.isfinite(sc.qm[j]) and np.isfinite(sc.qdm[j])):
            return STATUS_ESTIMATOR
    return 0


@njit(cache=True, _nrt=False, inline="always")
def measure_state(V: SimParams, st: SimState, k: int, t: float, x: np.ndarray,
                  sc: LoopScratch) -> int:
    """Step 1 of a control step, for any physics backend: from the true plant state ``x``
    (``[p, v, eta, omega]``, ... rotor speeds at 15:19) the true ``q``, ``q_dot`` and the
    state the controller sees ``qm``, ``qdm``, ``R_meas`` (with the estimator, from the IMU
    over the period just ended: the backend must have called :func:`accumulate_body_rate`
    at each physics step). Returns a STATUS_* code."""
    if not attitude_is_regular(x[6:9]):
        return STATUS_SINGULAR
    T, q, q_dot = sc.T, sc.q, sc.q_dot       # (bound once: each field access is a reference)
    euler_rate_matrix(x[6:9], T)
    rotation_zyx(x[6:9], sc.R)
    for j in range(3):
        q[j] = x[j]
        q[3 + j] = x[6 + j]
        q_dot[j] = x[3 + j]
        q_dot[3 + j] = T[j, 0] * x[9] + T[j, 1] * x[10] + T[j, 2] * x[11]
    if V.loop.est != 0:
        code = _estimate_state(V, st, k, t, x, sc)
        if code != 0:
            return code
    else:
        qm, qdm = sc.qm, sc.qdm
        copy_into(qm, q)
        copy_into(qdm, q_dot)
        nz = V.noise
        add_noise(st.rng, STREAM_STATE, nz.kind, nz.state[0:6], qm)
        add_noise(st.rng, STREAM_STATE, nz.kind, nz.state[6:12], qdm)
        for j in range(3):
            qm[3 + j] += nz.att_bias[j]
    if not attitude_is_regular(sc.qm[3:6]):
        return STATUS_SINGULAR
    rotation_zyx(sc.qm[3:6], sc.R_meas)
    return 0
