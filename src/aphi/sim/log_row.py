"""One row of the log per logged control step: the signals (:data:`LOG_FIELDS`, their units
in :mod:`aphi.sim.log_schema`), their columns, and :func:`log_control_row`, the columns every
physics backend shares."""


from __future__ import annotations

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi.control.actuator_compensation import (
    FDI_E,
    NONE,
)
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
)
from aphi.model.frames import (
    quat_from_euler,
)
from aphi.model.port_hamiltonian import (
    desired_hamiltonian,
)
from aphi.model.rotors import faulted_rotor_wrench
from aphi.sensing.ft_health import (
    H_FALLBACK,
    H_FAULT,
    H_HEALTHY,
    H_TRANS,
)
from aphi.sensing.ft_pipeline import (
    FTP_BAD,
    FTP_COM,
    FTP_CONTACT,
    FTP_FILT,
    FTP_RAW,
    FTP_TIP,
    FTP_UNB,
)
from aphi.sensing.ukf import UKF_NE, X_Q, ukf_nees
from aphi.sim.params import (
    SimParams,
    SimState,
)
from aphi.sim.scratch import LoopScratch

__all__ = ["LOG_FIELDS", "LOG_WIDTH", "log_control_row", "log_slices"]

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
