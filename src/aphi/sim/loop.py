"""The compiled multi-rate stepping loop (one implementation for one vehicle or a batch).

Per control period ``dt_control`` (zero-order hold, the paper's 1 kHz):

1. the state the controller sees: the true state plus the measurement noise (34) and a
   constant attitude-estimate error (``state_source = true``), or the UKF's estimate
   (``estimated``): an IMU sample of the true motion, a motion-capture pose when one is due
   (it reaches the filter ``latency`` later), and one filter step (:func:`ukf_step`),
2. the F/T sensor sample and pipeline when due (sensor rate; also between control steps),
3. the observers, from the last two measured states and the input held in between,
4. reference ``p_d(t)`` -> position tracker (73)-(76) (with optional integral action) ->
   ``eta*``, ``u_o``,
5. the wrench the controller uses, from the configured source: the true wrench (scheduled
   wrenches and the tool-tip contact, + noise (51)), the F/T pipeline, the Lyapunov observer
   or the momentum observer,
6. IDA-PBC (29) + pre-compensation (8) -> plant input ``u`` (with ``control.law = "indi"``
   the attitude torque is INDI's instead, :mod:`aphi.control.indi`, toward the same
   target); a singular attitude or a non-finite input stops that vehicle with a status
   code (nothing non-finite is applied);
   with the actuator model, ``u`` is allocated to rotor speeds (with saturation), the
   optional compensation of the motor lag leads them (:mod:`aphi.control.actuator_compensation`,
   on the ESC telemetry or the controller's motor model), and the motors' first-order
   dynamics produce the actual input,
7. log one row, then ``n_sub`` RK4 physics steps with ``u`` held.

Vehicles are independent: :func:`advance` spreads blocks of them over threads (the compiled
loop runs without the GIL); a run is resumable: the loop advances ``SimState`` in place from
its step counter up to ``k_end``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi.control.actuator_compensation import (
    FDI_E,
    NONE,
    ROTOR_SPEED_FEEDBACK,
    SAT_COMP,
    SOURCE_TELEMETRY,
    effective_allocation,
    effectiveness_start,
    effectiveness_update,
    hold_command,
    model_rotor_speed,
    squared_speed_command,
)
from aphi.control.idapbc import Controller, idapbc_plant_input
from aphi.control.impedance import (
    I_ACT_PAID,
    I_ACT_REFUND,
    I_ACT_UNPAID,
    I_CONTACT,
    I_HARVEST,
    I_PAID,
    I_REFUND,
    I_S,
    I_SPILL,
    I_TANK,
    I_WSWITCH,
    blend_gains,
    impedance_step,
    tank_actuator_port,
)
from aphi.control.indi import (
    I_ALPHA,
    I_OMEGA_PREV,
    I_TAU,
    I_TAU_HELD,
    LAW_INDI,
    indi_target_acceleration,
    indi_torque,
    lowpass2_step,
)
from aphi.control.tracker import (
    Tracker,
    contact_torque_feedforward,
    position_tracker,
    tracker_integral,
)
from aphi.model.frames import (
    attitude_is_regular,
    euler_rate_matrix,
    euler_rate_matrix_inv,
    matvec3,
    quat_exp,
    quat_from_euler,
    quat_mul,
    quat_rotation,
    rotation_zyx,
)
from aphi.model.plant import plant_acceleration
from aphi.model.port_hamiltonian import (
    desired_dissipation_power,
    desired_hamiltonian,
    desired_potential,
)
from aphi.model.rotors import allocate, faulted_rotor_wrench, rotor_wrench
from aphi.sensing.ft_health import (
    H_FALLBACK,
    H_FAULT,
    H_HEALTHY,
    H_TRANS,
    ft_fallback_step,
    ft_health_sample,
    ft_inject,
)
from aphi.sensing.ft_pipeline import (
    FTP_BAD,
    FTP_COM,
    FTP_CONTACT,
    FTP_FILT,
    FTP_RAW,
    FTP_TIP,
    FTP_UNB,
    ft_pipeline_step,
)
from aphi.sensing.ft_sensor import ft_sensor_measure
from aphi.sensing.imu_mocap import imu_measure, mocap_dropped, mocap_measure
from aphi.sensing.noise import (
    STREAM_STATE,
    STREAM_TELEMETRY,
    STREAM_WRENCH,
    add_noise,
    gaussian,
)
from aphi.sensing.observers import lyapunov_observer_update, momentum_observer_update
from aphi.sensing.ukf import UKF_NE, X_Q, estimate_to_state, ukf_nees, ukf_step
from aphi.sim.disturbances import scheduled_wrench
from aphi.sim.integrator import actuator_port_power, closed_loop_derivative, rk4_step
from aphi.sim.params import (
    NXS,
    STATUS_ESTIMATOR,
    STATUS_NONFINITE,
    STATUS_SINGULAR,
    WS_FT,
    WS_MOMENTUM,
    WS_OBSERVER,
    WS_TRUE,
    SimParams,
    SimState,
)
from aphi.sim.reference import reference_at, reference_state_at
from aphi.sim.scratch import COMP_ROWS, LoopScratch
from aphi.sim.views import new_scratch, state_at, vehicle_at

__all__ = ["LOG_FIELDS", "LOG_WIDTH", "accumulate_body_rate", "advance",
           "control_input", "ft_process_sample",
           "log_control_row", "log_slices", "measure_state"]

LOG_FIELDS: tuple[tuple[str, int], ...] = (
    ("t", 1), ("p", 3), ("v", 3), ("eta", 3), ("eta_dot", 3), ("omega", 3),
    ("u", 4), ("u_es", 4), ("u_di", 4), ("u_w", 4), ("u_o", 4), ("u_i", 4),
    ("eta_star", 3), ("p_d", 3), ("v_d", 3), ("w_ext", 6), ("w_ctrl", 6),
    ("H_d", 1), ("E_in", 1), ("E_diss", 1), ("E_abs", 1), ("W_ref", 1),
    ("P_in", 1), ("P_diss", 1),
    ("q_meas", 6), ("q_dot_meas", 6), ("w_tip", 6),
    ("ft_raw", 6), ("ft_filtered", 6), ("ft_unbiased", 6), ("ft_com", 6), ("ft_tip", 6),
    ("ft_contact", 1), ("ft_bad_samples", 1), ("w_observer", 6), ("w_momentum", 6),
    ("f_contact", 3), ("f_normal", 1), ("penetration", 1), ("f_press", 1),
    ("u_actual", 4), ("rotor_speed", 4), ("saturation", 1),
    ("imu", 6), ("est_omega", 3), ("est_bias", 6), ("est_sigma", 15), ("est_nees", 1),
    ("est_nis", 1), ("mocap_age", 1),
    ("omega_des", 4), ("omega_cmd", 4), ("rotor_speed_fb", 4), ("E_act", 1), ("P_act", 1),
    ("impedance_blend", 1), ("contact_detected", 1), ("N_diag", 3), ("W_switch", 1),
    ("tank_J", 1), ("tank_paid_J", 1), ("tank_refunded_J", 1), ("tank_spilled_J", 1),
    ("tank_harvested_J", 1),
    ("ft_fault", 1), ("ft_healthy", 1), ("wrench_fallback", 1), ("ft_fallback_transitions", 1),
    ("rotor_effectiveness", 4), ("tank_actuator_paid_J", 1), ("tank_actuator_refunded_J", 1),
    ("tank_actuator_unpaid_J", 1),
)
"""Logged signals (name, width), one row per control step. Units: s, m, m/s, rad, rad/s,
N and N m (``u*``: ``[thrust, torque]``), ``w_*``: ``[f world, tau body]`` at the CoM except
``w_tip`` (true tip wrench, world frame, at the tip), ``ft_raw/filtered/unbiased`` (sensor
frame ``F_S``, about ``P_S``), ``ft_com`` (pipeline output for the controller, CoM) and
``ft_tip`` (pipeline's tip wrench, world); J, W. ``q_meas``, ``q_dot_meas``: the (noisy)
state the controller and the observers saw. ``f_contact`` (world), ``f_normal`` (N) and
``penetration`` (m, > 0 in contact) of the tool-tip contact; ``f_press``: the tracker's
pressing force. ``u_actual``: the input the rotors produce (``= u`` without the actuator
model), ``rotor_speed`` (rad/s), ``saturation``: the allocation's flag (1 yaw, 2 roll/pitch
reduced, 4 thrust clipped). With ``state_source = estimated`` (NaN otherwise): ``imu``
(``[a_m (m/s^2), w_m (rad/s)]``, body), the filter's angular velocity (body) and biases
``[b_a, b_g]``, the standard deviations of its 15 error states ``[p, v, theta (body), b_a,
b_g]``, its NEES against the true state (chi-square, 15 dof), the NIS of a pose fused at that
step (6 dof; NaN when none) and the age of the newest fused pose (s). With the rotor model:
``omega_des`` the rotor speeds of the IDA-PBC input, ``omega_cmd`` what was commanded (the
same without compensation), ``rotor_speed_fb`` the rotor speeds the compensation fed back
(telemetry or the controller's model; NaN without compensation), ``E_act``/``P_act`` the
actuator port of the energy balance (J, W). Variable impedance (:mod:`aphi.control.impedance`):
the blend ``s`` of the gains (0 free flight, 1 contact), the contact flag, the diagonal of the
current ``N``, the work of the switching on the true state ``W_switch`` (J); the tank's level
and its cumulative paid, refunded, spilled and harvested energy (J; 0 without the tank). F/T
faults and fallback (:mod:`aphi.sensing.ft_health`): the kind of the injected fault active
at the last sample (0 none, 1 stuck, 2 NaN, 3 dropout, 4 saturation, 5 bias jump), the
monitor's healthy flag and whether the controller used the observer's wrench (NaN without
the fallback), and the count of fallback transitions. ``rotor_effectiveness``: the
controller's estimate of each rotor's effectiveness (NaN without the estimation). With the
tank on the rotor model (``idapbc.tank.actuator_port``): the actuator port's metered work it
paid, took back and could not pay (J)."""


def _offsets() -> tuple[int, ...]:
    out, c = [], 0
    for _, width in LOG_FIELDS:
        out.append(c)
        c += width
    out.append(c)
    return tuple(out)


(C_T, C_P, C_V, C_ETA, C_ETAD, C_OMEGA, C_U, C_UES, C_UDI, C_UW, C_UO, C_UI, C_ETAS, C_PD,
 C_VD, C_WEXT, C_WCTRL, C_HD, C_EIN, C_EDISS, C_EABS, C_WREF, C_PIN, C_PDISS,
 C_QM, C_QDM, C_WTIP, C_FTRAW, C_FTFILT, C_FTUNB, C_FTCOM, C_FTTIP, C_FTCONTACT, C_FTBAD,
 C_WOBS, C_WMOM, C_FCONTACT, C_FNORMAL, C_PEN, C_FPRESS, C_UACT, C_ROTOR, C_SAT,
 C_IMU, C_EOMEGA, C_EBIAS, C_ESIGMA, C_ENEES, C_ENIS, C_MAGE, C_OMDES, C_OMCMD, C_OMFB,
 C_EACT, C_PACT, C_IMPS, C_IMPC, C_NDIAG, C_WSW, C_TANK, C_TPAID, C_TREF, C_TSPILL, C_THARV,
 C_FTFAULT, C_FTHEALTHY, C_FALLBACK, C_FTTRANS, C_EFF, C_TAPAID, C_TAREF, C_TAUNPAID,
 LOG_WIDTH) = _offsets()


def log_slices() -> dict[str, slice]:
    """Column slice of each logged signal."""
    offs = _offsets()
    return {name: slice(offs[j], offs[j + 1]) for j, (name, _) in enumerate(LOG_FIELDS)}


@njit(cache=True, _nrt=False)
def _ft_sample(V: SimParams, st: SimState, t: float, x: np.ndarray, R: np.ndarray,
               R_meas: np.ndarray, work: np.ndarray) -> None:
    """Take one F/T sample of the true state at time ``t`` and run the pipeline on it."""
    deriv = work[0]
    wt = work[5, :6]
    tmp = work[6:16, :6]
    # true wrench at the tip (and, for a tool with mass, the accelerations)
    closed_loop_derivative(V.body, V.ctrl, V.sched, V.contact, V.rotors, t, x, st.u, st.u_o, wt,
                           deriv, R, tmp, st.omega_cmd)
    w_tip = work[3, :6]
    for j in range(6):
        w_tip[j] = tmp[6, j]
    ft = V.ft
    sat = ft_sensor_measure(R, w_tip, deriv[3:6], x[9:12], deriv[9:12], V.body.g, ft.R_SB,
                            ft.d_s, ft.d_l, ft.tool_mass, ft.r_c, ft.noise, ft.drift, ft.range,
                            ft.dt, st.ft_bias, st.rng, st.ft_meas, work[4, :6])
    in_contact = False
    for j in range(6):
        if w_tip[j] != 0.0:
            in_contact = True
    ft_process_sample(V, st, t, sat, in_contact, R_meas)


@njit(cache=True, _nrt=False)
def ft_process_sample(V: SimParams, st: SimState, t: float, saturated: bool,
                      in_contact: bool, R_meas: np.ndarray) -> None:
    """One raw F/T sample ``st.ft_meas`` of any physics backend: the injected faults
    (:mod:`aphi.sensing.ft_health`), the pipeline (unless the sample dropped out) and the
    health monitor's streaks."""
    ft, f = V.ft, V.ftp
    delivered, sat_fault = ft_inject(V.fth, t, st.ft_meas, st.fth)
    sat = saturated or sat_fault
    if delivered:
        ft_pipeline_step(st.ft_meas, sat, in_contact, R_meas, ft.R_SB, ft.d_s, ft.d_l, f.sos,
                         f.zi, st.ft_z, st.ftp, ft.dt, f.bias_tau, f.t_initial, f.f_thr,
                         f.tau_thr, f.hold, f.use_flag != 0)
    ft_health_sample(V.fth, st.fth, st.ft_meas, sat, delivered, ft.dt)


COMP_STEP_S = 1e-5
"""Step of the central difference of the control law along the predicted motion (s)."""


@njit(cache=True, _nrt=False, inline="always")
def accumulate_body_rate(st: SimState, omega_before: np.ndarray,
                         omega_after: np.ndarray, h: float) -> None:
    """Add one physics step (``h`` s) of the body rate to the IMU's integral over the
    current sample period (trapezoid); every physics backend calls it after each step."""
    for j in range(3):
        st.imu_w_int[j] += 0.5 * h * (omega_before[j] + omega_after[j])


@njit(cache=True, _nrt=False)
def _metered_port(V: SimParams, st: SimState, sc: LoopScratch, A: np.ndarray,
                  s0: np.ndarray, dt: float) -> None:
    """Book in the tank the actuator port of the coming period as the controller meters it:
    the delivered input ``A diag(e_hat) s`` with ``s`` the motor model's mean over the period
    (``s0`` now, ``omega_hat`` at its end), on the state and model it has."""
    ua = sc.comp[COMP_ROWS - 1, 0:4]
    for r in range(4):
        s0[r] = 0.5 * (s0[r] + st.omega_hat[r] * st.omega_hat[r])
    for r in range(4):
        acc = 0.0
        for c in range(4):
            acc += A[r, c] * s0[c]
        ua[r] = acc
    b = sc.w_tmp[0:3]
    for j in range(3):
        b[j] = sc.R_meas[j, 2]
    ctrl = V.ctrl
    p = actuator_port_power(ctrl.m, ctrl.J_inv, ctrl.m_d, ctrl.N, sc.qm[3:6], st.u, ua,
                            sc.qdm, b)
    tank_actuator_port(V.imp, st.imp, p * dt)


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
    nz = V.imu
    imu_measure(sc.T_est, a_avg, w_avg, V.body.g, nz.acc_std, nz.gyro_std, nz.acc_walk,
                nz.gyro_walk, dt, st.imu_bias, st.rng, st.imu)


@njit(cache=True, _nrt=False, inline="always")
def _estimate_state(V: SimParams, st: SimState, k: int, t: float, x: np.ndarray,
                    sc: LoopScratch) -> int:
    """IMU sample of the true motion, motion-capture capture and one UKF step at control
    step ``k``; writes the controller's state ``qm = [p, eta]``, ``qdm = [v, eta_dot]`` and
    ``omega_hat`` from the estimate. Returns a STATUS_* code."""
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
    nis = ukf_step(st.ukf_x, st.ukf_P, st.ukf_imu, st.ukf_meas, k, lat, imu, V.body.g, dt,
                   uk.Q, uk.r, uk.w, sc.ukf_ws)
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


@njit(cache=True, _nrt=False)
def _telemetry_sample(V: SimParams, st: SimState, k: int) -> None:
    """ESC telemetry: remember the true rotor speeds of this control step; when a sample is
    due, read the ones of ``delay`` steps ago with white noise (held until the next)."""
    tp = V.telem
    L = st.telem_buf.shape[0]
    copy_into(st.telem_buf[k % L], st.x[15:19])
    if k % tp.div == 0:
        j = max(k - tp.delay, 0) % L
        for r in range(4):
            st.telem_meas[r] = st.telem_buf[j, r]
            if tp.noise > 0.0:
                st.telem_meas[r] += tp.noise * gaussian(st.rng, STREAM_TELEMETRY)


@njit(cache=True, _nrt=False)
def _control_law(ctrl: Controller, trk: Tracker, q: np.ndarray, qd: np.ndarray,
                 w: np.ndarray, a_ff: np.ndarray, tau_ff: np.ndarray, cs: np.ndarray,
                 u: np.ndarray, ctmp: np.ndarray) -> bool:
    """The tracker and IDA-PBC + pre-compensation input at ``(q, qd, w)`` with the reference
    ``cs[9] = [p_d, v_d]``, its pressing force ``cs[13, 4]``, the tracker's integral held
    (``a_ff``) and the feed-forward's torque ``tau_ff``, without touching the loop state."""
    p_d, v_d, eta_star, u_o = cs[9, 0:3], cs[9, 3:6], cs[10, 0:3], cs[11, 0:4]
    if not position_tracker(q[:3], qd[:3], q[3:6], p_d, v_d, a_ff, ctrl.m, ctrl.g, trk.K_p,
                            trk.K_d, trk.s_max, trk.psi, cs[13, 4], eta_star, u_o):
        return False
    if trk.ff != 0:
        contact_torque_feedforward(eta_star, tau_ff, ctrl.K_p, ctmp[0:3, 0:3])
    return idapbc_plant_input(q, qd, w, eta_star, u_o, ctrl.m, ctrl.g, ctrl.J, ctrl.J_inv,
                              ctrl.m_d, ctrl.N, ctrl.N_inv, ctrl.K_p, ctrl.k_d, ctrl.k_T,
                              ctrl.K_R, cs[14:19, 0:4], u, ctmp)


@njit(cache=True, _nrt=False)
def _indi_input(V: SimParams, st: SimState, k: int, sc: LoopScratch) -> bool:
    """INDI's body torque (:mod:`aphi.control.indi`) into ``st.u[1:4]`` (the thrust stays
    IDA-PBC's): the angular acceleration and the delivered torque of the last period through
    the synchronized low-pass, the target impedance's acceleration, the increment. False if
    not finite."""
    z, ind, ctrl = st.indi, V.indi, V.ctrl
    qm, qdm, tmp = sc.qm, sc.qdm, sc.otmp
    alpha, tau_del, eta_dd = tmp[19, 0:3], tmp[19, 3:6], tmp[18, 0:3]
    omega, ua = tmp[18, 3:6], tmp[9, 0:4]
    Ti = tmp[10:13, 0:3]
    dt = V.loop.dt
    euler_rate_matrix_inv(qm[3:6], Ti)
    matvec3(Ti, qdm[3:6], omega)
    held = z[I_TAU_HELD:I_TAU_HELD + 3]
    w_prev = z[I_OMEGA_PREV:I_OMEGA_PREV + 3]
    for j in range(3):
        alpha[j] = (omega[j] - w_prev[j]) / dt if k > 0 else 0.0
        w_prev[j] = omega[j]
    if V.rotors.enabled != 0:
        # the rotors' torque A Omega^2 of the telemetry's or the motor model's speeds, the
        # mean of the period's two ends
        rotor_wrench(st.alloc[0], st.telem_meas if ind.telemetry != 0 else st.omega_hat, ua)
        for j in range(3):
            tau_del[j] = 0.5 * (ua[1 + j] + held[j]) if k > 0 else ua[1 + j]
            held[j] = ua[1 + j]
    else:
        copy_into(tau_del, held)              # ideal actuators: the command held
    lowpass2_step(ind.Ad, ind.Bd, z[I_ALPHA:I_ALPHA + 3], z[I_ALPHA + 3:I_ALPHA + 6], alpha)
    lowpass2_step(ind.Ad, ind.Bd, z[I_TAU:I_TAU + 3], z[I_TAU + 3:I_TAU + 6], tau_del)
    indi_target_acceleration(qm[3:6], qdm[3:6], sc.eta_star, sc.w_ctrl[3:6], sc.u_o[1:4],
                             ctrl.N_inv, ctrl.K_p, ctrl.K_bar_R, eta_dd)
    u = st.u
    indi_torque(ctrl.J, qm[3:6], qdm[3:6], eta_dd, z[I_ALPHA:I_ALPHA + 3], z[I_TAU:I_TAU + 3],
                u[1:4], tmp[10:18, 0:3])
    for j in range(3):
        if not np.isfinite(u[1 + j]):
            return False
    if V.rotors.enabled == 0:
        for j in range(3):
            held[j] = u[1 + j]
    return True


@njit(cache=True, _nrt=False)
def _compensate(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch
                ) -> bool:
    """The compensated rotor-speed command (:mod:`aphi.control.actuator_compensation`) into
    ``st.omega_cmd`` from the allocation ``st.omega_des``; False if something is not
    finite.

    ``ds_des/dt`` is the derivative of the *clipped* allocation of the whole control law
    along the vehicle's predicted actual motion: the plant's acceleration under the input the
    rotors deliver (``A Omega_hat^2`` of the model's or the telemetry's speeds) and the
    controller's wrench, the wrench along its (low-passed) slope, the reference along the
    segment it is on; a central difference at ``+- h``."""
    cs, qm, qdm, w = sc.comp, sc.qm, sc.qdm, sc.w_ctrl
    dt = V.loop.dt
    cp, ctrl, rot = V.comp, V.ctrl, V.rotors
    A, A_inv = st.alloc[0], st.alloc[1]      # with the effectiveness estimate, if any
    # the slope of the controller's wrench over the last period (low-passed if configured)
    wr = st.w_rate
    a = 1.0 if cp.tau_w <= 0.0 else dt / (cp.tau_w + dt)
    for j in range(6):
        slope = (w[j] - st.w_prev[j]) / dt if k > 0 else 0.0
        wr[j] += a * (slope - wr[j])
        st.w_prev[j] = w[j]
    # the rotor speeds the law works from: telemetry (feedback on it) or the motor model
    fb = (st.telem_meas if cp.source == SOURCE_TELEMETRY and cp.method == ROTOR_SPEED_FEEDBACK
          else st.omega_hat)
    # q_ddot of the plant under the input the rotors deliver
    ua, w2 = cs[8, 0:4], cs[5, 0:4]
    for r in range(4):
        w2[r] = fb[r] * fb[r]
    for r in range(4):
        acc = 0.0
        for c in range(4):
            acc += A[r, c] * w2[c]
        ua[r] = acc
    qdd = cs[6]
    plant_acceleration(qdm, qm[3:6], ua, w, ctrl.m, ctrl.g, ctrl.J, ctrl.J_inv,
                       cs[20:29, 0:3], sc.work[4], sc.deriv, qdd)
    # the reference at t along the segment (or blend) it goes on with: one-sided at a corner
    p_ref, v_ref, a_ref = cs[12, 0:3], cs[12, 3:6], cs[13, 0:3]
    f0, f_rate = reference_state_at(t, V.ref.points[: V.ref.n], V.ref.blend, p_ref, v_ref,
                                    a_ref, True)
    h = COMP_STEP_S
    om_p, om_m, u_pm, tau_ff = cs[29, 0:4], cs[30, 0:4], cs[19, 0:4], cs[31, 0:3]
    ff_T = V.trk.ff_T
    for sgn in (1.0, -1.0):
        q, qd, ws = cs[0], cs[1], cs[2]
        for j in range(6):
            q[j] = qm[j] + sgn * h * qdm[j]
            qd[j] = qdm[j] + sgn * h * qdd[j]
            ws[j] = w[j] + sgn * h * wr[j]
        for j in range(3):              # the feed-forward's torque along its own low-pass
            tau_ff[j] = ws[3 + j] if ff_T[j] <= 0.0 else (
                st.trk_ff[j] + sgn * h * (w[3 + j] - st.trk_ff[j]) / (ff_T[j] + dt))
        for j in range(3):
            cs[9, j] = p_ref[j] + sgn * h * v_ref[j] + 0.5 * h * h * a_ref[j]
            cs[9, 3 + j] = v_ref[j] + sgn * h * a_ref[j]
        cs[13, 4] = f0 + sgn * h * f_rate
        if not attitude_is_regular(q[3:6]):
            return False
        if not _control_law(ctrl, V.trk, q, qd, ws, sc.a_ff, tau_ff, cs, u_pm, sc.ctmp):
            return False
        allocate(A_inv, u_pm, rot.w2_min, rot.w2_max, om_p if sgn > 0.0 else om_m,
                 sc.ctmp[0:3, 0:4])
    s_des, s_rate, cmd = cs[3, 0:4], cs[7, 0:4], cs[4, 0:4]
    for r in range(4):
        s_des[r] = st.omega_des[r] * st.omega_des[r]
        s_rate[r] = (om_p[r] * om_p[r] - om_m[r] * om_m[r]) / (2.0 * h)
    squared_speed_command(cp.method, s_des, s_rate, fb, math.sqrt(max(rot.w2_min, 1.0)),
                          cp.tau_up, cp.tau_down, cp.k, cmd)
    # through the allocation's priority saturation again, as the wrench A Omega |Omega|
    uc = cs[8, 0:4]
    for r in range(4):
        w2[r] = cmd[r] * abs(cmd[r])
        if not np.isfinite(w2[r]):
            return False
    for r in range(4):
        acc = 0.0
        for c in range(4):
            acc += A[r, c] * w2[c]
        uc[r] = acc
    if allocate(A_inv, uc, rot.w2_min, rot.w2_max, st.omega_cmd,
                sc.ctmp[0:3, 0:4]) != 0:
        st.sat[0] |= SAT_COMP
    copy_into(st.rotor_fb, fb)
    model_rotor_speed(st.omega_hat, st.omega_cmd, cp.tau_up, cp.tau_down, dt)
    return True


@njit(cache=True, _nrt=False, inline="always")
def control_input(V: SimParams, st: SimState, k: int, t: float,
                  sc: LoopScratch) -> int:
    """Steps 3-6 of a control step, for any physics backend, after :func:`measure_state` and
    the F/T sample: observers, reference and tracker, the controller's wrench (for the
    ``true`` source ``sc.w_ctrl`` must hold the true CoM wrench on entry), IDA-PBC +
    pre-compensation into ``st.u``, rotor allocation, and the set-point work on ``H_d``.
    Returns a STATUS_* code (nothing non-finite is written to ``st.u`` then)."""
    qm, qdm = sc.qm, sc.qdm
    dt_c = V.loop.dt
    ctrl, trk, obs = V.ctrl, V.trk, V.obs
    # 3. observers: from the previous measured state over the held input
    if k > 0:
        if obs.lyap != 0:
            lyapunov_observer_update(st.q_meas, st.qd_meas, qm, qdm, st.u, dt_c, obs.m,
                                     V.body.g, obs.J, obs.c_o, st.obs_wq, st.obs_w, sc.otmp)
        if obs.mom != 0:
            momentum_observer_update(st.q_meas, st.qd_meas, qm, qdm, st.u, dt_c, obs.m,
                                     V.body.g, obs.J, obs.K, st.mom_w, sc.otmp)
    copy_into(st.q_meas, qm)
    copy_into(st.qd_meas, qdm)
    # 4. reference and tracker
    ref = V.ref.points[: V.ref.n]
    sc.f_press[0] = reference_at(t, ref, sc.p_d, sc.v_d, sc.w_tmp[0:3], V.ref.blend)
    tracker_integral(sc.p_d, qm[:3], trk.K_i, trk.i_max, dt_c, st.trk_int, sc.a_ff)
    if not position_tracker(qm[:3], qdm[:3], qm[3:6], sc.p_d, sc.v_d, sc.a_ff, ctrl.m,
                            ctrl.g, trk.K_p, trk.K_d, trk.s_max, trk.psi, sc.f_press[0],
                            sc.eta_star, sc.u_o):
        return STATUS_SINGULAR
    # 5. the wrench the controller uses
    source = V.loop.wrench_source
    if source == WS_FT:
        if V.fth.enabled != 0 and ft_fallback_step(V.fth, st.fth, st.ftp[FTP_COM:FTP_COM + 3],
                                                   st.obs_w[0:3], t, dt_c):
            copy_into(sc.w_ctrl, st.obs_w)          # the sensor is unhealthy: the observer
        else:
            copy_into(sc.w_ctrl, st.ftp[FTP_COM:FTP_COM + 6])
    elif source == WS_OBSERVER:
        copy_into(sc.w_ctrl, st.obs_w)
    elif source == WS_MOMENTUM:
        copy_into(sc.w_ctrl, st.mom_w)
    else:
        add_noise(st.rng, STREAM_WRENCH, V.noise.kind, V.noise.wrench, sc.w_ctrl)
    if trk.ff != 0:
        # the measured torque through the feed-forward's low-pass (as it is with ff_T = 0)
        for j in range(3):
            fa = 1.0 if trk.ff_T[j] <= 0.0 else dt_c / (trk.ff_T[j] + dt_c)
            st.trk_ff[j] += fa * (sc.w_ctrl[3 + j] - st.trk_ff[j])
        contact_torque_feedforward(sc.eta_star, st.trk_ff, ctrl.K_p, sc.otmp[0:3, 0:3])
    # 5b. variable impedance and energy tank: the gains of this step
    imp = V.imp
    if imp.mode != 0 or imp.tank != 0:
        b = sc.w_tmp[0:3]
        for j in range(3):
            b[j] = sc.R_meas[j, 2]
        p_diss = desired_dissipation_power(b, qdm, ctrl.k_bar_T, ctrl.K_bar_R)
        if impedance_step(imp, st.imp, sc.w_ctrl[0:3], qdm[3:6], sc.q_dot[3:6], p_diss, dt_c):
            blend_gains(imp, st.imp[I_S], ctrl.N, ctrl.N_inv, ctrl.K_bar_R, ctrl.K_R,
                        sc.otmp[0:3, 0:3])
    rot = V.rotors
    if rot.enabled != 0 and V.telem.enabled != 0:
        _telemetry_sample(V, st, k)
    # 6. IDA-PBC + pre-compensation on the measured state (with INDI: its attitude torque)
    if not idapbc_plant_input(qm, qdm, sc.w_ctrl, sc.eta_star, sc.u_o, ctrl.m, ctrl.g, ctrl.J,
                              ctrl.J_inv, ctrl.m_d, ctrl.N, ctrl.N_inv, ctrl.K_p, ctrl.k_d,
                              ctrl.k_T, ctrl.K_R, st.comps, st.u, sc.ctmp):
        return STATUS_NONFINITE
    if V.indi.law == LAW_INDI and not _indi_input(V, st, k, sc):
        return STATUS_NONFINITE
    if rot.enabled != 0:
        A, A_inv = st.alloc[0], st.alloc[1]
        s0 = sc.comp[COMP_ROWS - 2, 0:4]       # the motor model's s = Omega^2 now
        if V.imp.act != 0:
            for r in range(4):
                s0[r] = st.omega_hat[r] * st.omega_hat[r]
        if V.comp.fdi != 0:
            # rotor effectiveness from the momentum observer's residual over the last period;
            # the allocation below works with A diag(e_hat)
            if k > 0:
                b = sc.w_tmp[0:3]
                for j in range(3):
                    b[j] = sc.R_meas[j, 2]
                on_observer = V.fth.enabled != 0 and st.fth[H_FALLBACK] != 0.0
                effectiveness_update(V.comp, rot.A_ctrl, rot.A_ctrl_inv, obs.K, st.fdi, st.u,
                                     st.mom_w, sc.w_ctrl, b, dt_c, on_observer,
                                     sc.comp[0:6, 0:5])
                effective_allocation(rot.A_ctrl, rot.A_ctrl_inv, st.fdi, A, A_inv)
            else:
                effectiveness_start(st.fdi, st.u, sc.w_ctrl)
        if V.comp.method == NONE:
            st.sat[0] = allocate(A_inv, st.u, rot.w2_min, rot.w2_max, st.omega_cmd,
                                 sc.ctmp[0:3, 0:4])
            copy_into(st.omega_des, st.omega_cmd)
        else:
            st.sat[0] = allocate(A_inv, st.u, rot.w2_min, rot.w2_max, st.omega_des,
                                 sc.ctmp[0:3, 0:4])
            if not _compensate(V, st, k, t, sc):
                return STATUS_NONFINITE
        if V.comp.fdi != 0:
            hold_command(st.fdi, st.omega_cmd)
        if V.comp.method == NONE and (V.imp.act != 0 or V.indi.law == LAW_INDI):
            # the motor model under the command (the compensation advances it itself): the
            # tank's metered port and INDI's delivered torque at the next step use it
            model_rotor_speed(st.omega_hat, st.omega_cmd, V.comp.tau_up, V.comp.tau_down, dt_c)
        if V.imp.act != 0:
            # the actuator port over the coming period, metered from the motor model, into
            # the tank
            _metered_port(V, st, sc, A, s0, dt_c)
    if k > 0:
        # H_d jumps when the set point moves: book that work (gravity terms cancel)
        g = V.body.g
        st.w_ref[0] += (desired_potential(sc.q, sc.eta_star, ctrl.m_d, g, ctrl.K_p)
                        - desired_potential(sc.q, st.eta_star, ctrl.m_d, g, ctrl.K_p))
    copy_into(st.eta_star, sc.eta_star)
    copy_into(st.u_o, sc.u_o)
    return 0


@njit(cache=True, _nrt=False, inline="always")
def log_control_row(V: SimParams, st: SimState, k: int, t: float, x: np.ndarray,
                    sc: LoopScratch, row: np.ndarray) -> None:
    """The log columns every backend shares: state, inputs, controller, sensing, rotors and
    the estimator (the physics-specific wrench, contact and energy columns are the
    backend's)."""
    # (fields bound once: each attribute access of a namedtuple member is a reference)
    q, q_dot, qm, qdm, w_ctrl = sc.q, sc.q_dot, sc.qm, sc.qdm, sc.w_ctrl
    eta_star, p_d, v_d = sc.eta_star, sc.p_d, sc.v_d
    u, comps, ftp, obs_w, mom_w = st.u, st.comps, st.ftp, st.obs_w, st.mom_w
    row[C_T] = t
    for j in range(3):
        row[C_P + j] = x[j]
        row[C_V + j] = x[3 + j]
        row[C_ETA + j] = x[6 + j]
        row[C_ETAD + j] = q_dot[3 + j]
        row[C_OMEGA + j] = x[9 + j]
        row[C_ETAS + j] = eta_star[j]
        row[C_PD + j] = p_d[j]
        row[C_VD + j] = v_d[j]
    for j in range(4):
        row[C_U + j] = u[j]
        row[C_UES + j] = comps[0, j]
        row[C_UDI + j] = comps[1, j]
        row[C_UW + j] = comps[2, j]
        row[C_UO + j] = comps[3, j]
        row[C_UI + j] = comps[4, j]
    for j in range(6):
        row[C_WCTRL + j] = w_ctrl[j]
        row[C_QM + j] = qm[j]
        row[C_QDM + j] = qdm[j]
        row[C_FTRAW + j] = ftp[FTP_RAW + j]
        row[C_FTFILT + j] = ftp[FTP_FILT + j]
        row[C_FTUNB + j] = ftp[FTP_UNB + j]
        row[C_FTCOM + j] = ftp[FTP_COM + j]
        row[C_FTTIP + j] = ftp[FTP_TIP + j]
        row[C_WOBS + j] = obs_w[j]
        row[C_WMOM + j] = mom_w[j]
    row[C_FPRESS] = sc.f_press[0]
    rot = V.rotors
    if rot.enabled != 0:
        faulted_rotor_wrench(rot.A, rot.faults, rot.n_faults, t, x[15:19],
                             row[C_UACT:C_UACT + 4])
    else:
        copy_into(row[C_UACT:C_UACT + 4], st.u)
    for j in range(4):
        row[C_ROTOR + j] = x[15 + j]
    if rot.enabled != 0:
        for j in range(4):
            row[C_OMDES + j] = st.omega_des[j]
            row[C_OMCMD + j] = st.omega_cmd[j]
            row[C_OMFB + j] = st.rotor_fb[j] if V.comp.method != NONE else np.nan
    row[C_SAT] = st.sat[0]
    row[C_FTCONTACT] = st.ftp[FTP_CONTACT]
    row[C_FTBAD] = st.ftp[FTP_BAD]
    ctrl = V.ctrl
    row[C_HD] = desired_hamiltonian(q, q_dot, eta_star, ctrl.m_d, ctrl.N, ctrl.K_p, V.body.g)
    im = st.imp
    row[C_IMPS] = im[I_S]
    row[C_IMPC] = im[I_CONTACT]
    for j in range(3):
        row[C_NDIAG + j] = ctrl.N[j, j]
    row[C_WSW] = im[I_WSWITCH]
    row[C_TANK] = im[I_TANK]
    row[C_TPAID] = im[I_PAID]
    row[C_TREF] = im[I_REFUND]
    row[C_TSPILL] = im[I_SPILL]
    row[C_THARV] = im[I_HARVEST]
    row[C_TAPAID] = im[I_ACT_PAID]
    row[C_TAREF] = im[I_ACT_REFUND]
    row[C_TAUNPAID] = im[I_ACT_UNPAID]
    fh = st.fth
    row[C_FTFAULT] = fh[H_FAULT]
    on = V.fth.enabled != 0
    row[C_FTHEALTHY] = fh[H_HEALTHY] if on else np.nan
    row[C_FALLBACK] = fh[H_FALLBACK] if on else np.nan
    row[C_FTTRANS] = fh[H_TRANS]
    for j in range(4):
        row[C_EFF + j] = st.fdi[FDI_E + j] if V.comp.fdi != 0 else np.nan
    if V.loop.est != 0:
        slot = k % st.ukf_x.shape[0]
        xe = st.ukf_x[slot]
        Pe = st.ukf_P[slot]
        xt, omega_hat = sc.x_true, sc.omega_hat
        for j in range(3):
            xt[j] = x[j]
            xt[3 + j] = x[3 + j]
            row[C_EOMEGA + j] = omega_hat[j]
        quat_from_euler(x[6:9], xt[X_Q:X_Q + 4])
        for j in range(6):
            xt[10 + j] = st.imu_bias[j]
            row[C_IMU + j] = st.imu[j]
            row[C_EBIAS + j] = xe[10 + j]
        for j in range(UKF_NE):
            row[C_ESIGMA + j] = np.sqrt(max(Pe[j, j], 0.0))
        row[C_ENEES] = ukf_nees(xe, Pe, xt, sc.ukf_ws)
        row[C_ENIS] = st.est_nis[0]
        row[C_MAGE] = t - st.est_fused_t[0]


@njit(cache=True, _nrt=False)
def _advance_vehicle(V: SimParams, st: SimState, k_end: int, log: np.ndarray,
                     sc: LoopScratch) -> None:
    """Vehicle ``V`` from its step counter to ``k_end`` (``log``: its rows; ``sc``: its work
    arrays). It and every kernel it calls are compiled without numba's reference counting
    (``_nrt=False``): they allocate nothing and only work on arrays their caller owns, so
    counting references would only cost time (two thirds of a physics step). Whatever such a
    kernel calls is compiled the same way, so no kernel of the step may allocate
    (:mod:`aphi._kernels`)."""
    work, deriv, R, u_o, w_tmp = sc.work, sc.deriv, sc.R, sc.u_o, sc.w_tmp
    body, ctrl, sched, contact, rotors = V.body, V.ctrl, V.sched, V.contact, V.rotors
    w_before = sc.w_before
    est = V.loop.est != 0                   # the IMU integrates the body rate
    x = st.x
    dt_c = V.loop.dt
    n_sub = V.loop.n_sub
    h = dt_c / n_sub
    ft_on, ft_div = V.ft.enabled != 0, V.ft.div
    log_every = V.loop.log_every
    while st.k[0] < k_end and st.status[0] == 0:
        k = st.k[0]
        t = k * dt_c
        if not attitude_is_regular(x[6:9]):
            st.status[0] = STATUS_SINGULAR
            break
        # 1. the state the controller sees
        code = measure_state(V, st, k, t, x, sc)
        if code != 0:
            st.status[0] = code
            break
        # 2. F/T sample at the control instant
        if ft_on and (k * n_sub) % ft_div == 0:
            _ft_sample(V, st, t, x, R, sc.R_meas, sc.ftwork)
        # the true CoM wrench (scheduled wrenches and the tool-tip contact), for that source
        if V.loop.wrench_source == WS_TRUE:
            if contact.enabled != 0:
                closed_loop_derivative(body, ctrl, sched, contact, rotors, t, x, st.u, st.u_o,
                                       sc.w_ctrl, deriv, R, work[6:16, :6], st.omega_cmd)
            else:                          # R: the true rotation, from measure_state
                scheduled_wrench(t, sched.rows, sched.table, R, sc.w_ctrl, sc.w_tip)
        # 3.-6. observers, tracker, wrench, IDA-PBC, allocation
        code = control_input(V, st, k, t, sc)
        if code != 0:
            st.status[0] = code
            break
        # 7. log (one control step in log_every)
        if k % log_every == 0 and k // log_every < log.shape[0]:
            row = log[k // log_every]
            ltmp = work[6:16, :6]
            ltmp[9, :] = 0.0
            ltmp[9, 4] = -np.inf
            closed_loop_derivative(body, ctrl, sched, contact, rotors, t, x, st.u, u_o, w_tmp,
                                   deriv, R, ltmp, st.omega_cmd)
            log_control_row(V, st, k, t, x, sc, row)
            for j in range(6):
                row[C_WEXT + j] = w_tmp[j]
                row[C_WTIP + j] = ltmp[6, j]          # scheduled + contact, at the tip
            for j in range(3):
                row[C_FCONTACT + j] = ltmp[9, j]
            row[C_FNORMAL] = ltmp[9, 3]
            row[C_PEN] = ltmp[9, 4]
            row[C_EIN] = x[12]
            row[C_EDISS] = x[13]
            row[C_EABS] = x[14]
            row[C_WREF] = st.w_ref[0]
            row[C_PIN] = deriv[12]
            row[C_PDISS] = deriv[13]
            row[C_EACT] = x[19]
            row[C_PACT] = deriv[19]
        # physics with the input held; F/T samples that fall between control instants
        for s in range(n_sub):
            if s > 0 and ft_on and (k * n_sub + s) % ft_div == 0:
                _ft_sample(V, st, t + s * h, x, R, sc.R_meas, sc.ftwork)
            if est:
                for j in range(3):
                    w_before[j] = x[9 + j]
            rk4_step(body, ctrl, sched, contact, rotors, t + s * h, h, x, st.u, u_o, work, R,
                     st.omega_cmd)
            if est:
                accumulate_body_rate(st, w_before, x[9:12], h)
        for j in range(NXS):
            if not np.isfinite(x[j]):
                st.status[0] = STATUS_NONFINITE
        st.k[0] = k + 1


@njit(cache=True, nogil=True)
def _advance_range(P: SimParams, S: SimState, first: int, stop: int, k_end: int,
                   log: np.ndarray) -> None:
    """Vehicles ``first .. stop - 1`` to control step ``k_end`` (without the GIL)."""
    for i in range(first, stop):
        _advance_vehicle(vehicle_at(P, i), state_at(S, i), k_end, log[i], new_scratch())


def threads() -> int:
    """Threads the batch is spread over: ``NUMBA_NUM_THREADS`` or the CPU count."""
    import os

    return max(1, int(os.environ.get("NUMBA_NUM_THREADS") or os.cpu_count() or 1))


def advance(P: SimParams, S: SimState, k_end: int, log: np.ndarray) -> None:
    """Advance every vehicle of the batch to control step ``k_end``, the vehicles spread over
    :func:`threads` threads in contiguous blocks (the compiled loop releases the GIL; this
    takes the place of a ``prange`` loop, whose compilation with the records took half a
    minute)."""
    n = S.k.shape[0]
    nt = min(threads(), n)
    if nt == 1:
        _advance_range(P, S, 0, n, k_end, log)
        return
    from concurrent.futures import ThreadPoolExecutor

    # a few blocks per thread, so vehicles that stop early do not leave a thread idle
    nb = min(n, 4 * nt)
    bounds = [round(j * n / nb) for j in range(nb + 1)]
    with ThreadPoolExecutor(max_workers=nt) as pool:
        for f in [pool.submit(_advance_range, P, S, bounds[j], bounds[j + 1], k_end, log)
                  for j in range(nb)]:
            f.result()
