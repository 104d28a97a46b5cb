"""INDI's stage of the control step (:mod:`aphi.control.indi`): its attitude torque replaces
IDA-PBC's in the plant input (the thrust stays IDA-PBC's)."""

from __future__ import annotations

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi.control.indi import (
    I_ALPHA,
    I_OMEGA_PREV,
    I_TAU,
    I_TAU_HELD,
    indi_target_acceleration,
    indi_torque,
    lowpass2_step,
)
from aphi.control.tracker import SetPoint
from aphi.model.frames import euler_rate_matrix_inv, matvec3
from aphi.model.rotors import rotor_wrench
from aphi.sim.params import SimParams, SimState
from aphi.sim.scratch import LoopScratch

__all__ = ["indi_input"]


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def indi_input(V: SimParams, st: SimState, k: int, sc: LoopScratch) -> bool:
    """INDI's body torque into ``st.u[1:4]`` (the thrust stays IDA-PBC's): the angular
    acceleration and the delivered torque of the last period through the synchronized
    low-pass, the target impedance's acceleration, the increment. Its state is ``st.law``
    (slots ``I_*`` of :mod:`aphi.control.indi`). False if not finite."""
    z, ind, ctrl = st.law, V.laws.indi, V.ctrl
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
    indi_target_acceleration(ctrl, qm[3:6], qdm[3:6], sc.w_ctrl[3:6],
                             SetPoint(sc.eta_star, sc.u_o), eta_dd)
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
