"""Variable impedance with an energy tank: the IDA-PBC gains ``N``, ``K_bar_R`` switched on
contact, and the tank that keeps the switching passive.

Gains. The controller blends between the free-flight gains ``(N_0, K_bar_R,0)`` (the
``idapbc`` section) and the contact gains ``(N_1, K_bar_R,1)`` with a blend ``s`` in [0, 1]:
``N(s) = (1 - s) N_0 + s N_1``, ``K_bar_R(s)`` likewise, and ``K_R(s)`` from Remark 1 (26).
Both ends are SPD and satisfy Remark 1, and both conditions are convex, so every point of the
blend does. ``s`` moves towards 1 while contact is detected and towards 0 otherwise, at
``1 / ramp_s`` per second. Contact is detected from the wrench the controller uses (the F/T
pipeline's, by default) with hysteresis: on above ``contact_on_N``, off below
``contact_off_N``.

Energy. The desired Hamiltonian has the kinetic part ``1/2 eta_dot^T N eta_dot``, so a change
``dN`` at a control step adds ``dH = 1/2 eta_dot^T dN eta_dot`` to ``H_d`` without any port
work: switching to a bigger ``N`` while rotating injects energy, switching back extracts it.
Proposition 2 then reads ``H_d(t) - H_d(0) = E_in - E_diss + W_ref + W_switch``.

Tank (Secchi, Stramigioli, Fantuzzi; the review of Califano et al., 2022). A storage ``T``
(J) that harvests the fraction ``beta`` of the power the controller dissipates,
``P_d = q_dot^T R_d q_dot``, pays every ``dH > 0`` and takes back every ``dH < 0``, between
``T_min`` and the capacity (what does not fit is spilled, i.e. dissipated). When the tank
cannot pay a step, the step of ``s`` is scaled to what the tank holds above ``T_min``
(``dH`` is linear in the step), so the blend slows or stops instead of injecting energy. The
extended balance is ``(H_d + T)(t) - (H_d + T)(0) = E_in - E_diss + beta E_harvest + W_ref -
E_spill + (W_switch - paid + refunded)``; the last bracket is zero when the controller's
state is the true state. All of it is computed by the controller from the state it sees.

Actuator port. On real rotors the input delivered is not the IDA-PBC input ``u``: the
deviation adds ``P_act`` (:func:`aphi.sim.integrator.actuator_port_power`) to ``dH_d/dt``, a
port no gain schedule controls. With ``tank.actuator_port`` the controller meters it each
control step from its own motor model (the delivered input ``A diag(e_hat) Omega_hat^2`` over
the period, its state and model) and books it in the tank like the switching: it pays
``P_act dt > 0`` while it holds energy above ``T_min`` and takes back ``P_act dt < 0``; what
it cannot pay is logged as *unpaid*, the energy the actuators put into ``H_d`` beyond the
tank. The extended balance gains the bracket ``(E_act - paid_act + refunded_act)``, which is
the unpaid work plus the meter's error (the motor model against the real rotors, the seen
state against the true one).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import inv3

__all__ = ["IMP_WIDTH", "I_ACT_PAID", "I_ACT_REFUND", "I_ACT_UNPAID", "I_CONTACT", "I_HARVEST",
           "I_PAID", "I_REFUND", "I_S", "I_SPILL", "I_TANK", "I_WSWITCH", "Impedance",
           "blend_gains", "impedance_record", "impedance_step",
           "tank_actuator_port"]

# state of one vehicle: blend, contact flag, tank level, paid, refunded, spilled,
# harvested, switching work on the true state, the actuator port paid, refunded and unpaid (J)
(I_S, I_CONTACT, I_TANK, I_PAID, I_REFUND, I_SPILL, I_HARVEST, I_WSWITCH, I_ACT_PAID,
 I_ACT_REFUND, I_ACT_UNPAID, IMP_WIDTH) = range(12)


class Impedance(NamedTuple):
    """Gain schedule and tank of one vehicle (a batch has a leading vehicle axis)."""

    mode: int       # int: 0 fixed gains, 1 switched on contact
    N0: np.ndarray  # (3, 3) free-flight N (kg m^2)
    N1: np.ndarray  # (3, 3) contact N
    Kb0: np.ndarray  # (3, 3) free-flight K_bar_R (N m s/rad)
    Kb1: np.ndarray  # (3, 3) contact K_bar_R
    k_d: float      # 1/s (Remark 1)
    on: float       # N: contact detected above
    off: float      # N: released below
    rate: float     # 1/s: blend rate (inf: immediate)
    tank: int       # int: the tank is on
    cap: float      # J
    t_min: float    # J
    beta: float     # harvested fraction of the dissipated power
    t0: float       # J: initial level
    act: int        # int: the tank meters the actuator port

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Impedance:
        """The record of ``cfg.idapbc``'s schedule and tank."""
        return impedance_record(cfg.idapbc, cfg.vehicle.rotors.enabled)


def impedance_record(gains: Any, rotors_enabled: bool = False) -> Impedance:
    """The record of an :class:`~aphi.config.models.IdaPbcConfig` (its ``schedule`` and
    ``tank``); the actuator port is metered only on the rotor model
    (``rotors_enabled``)."""
    sch, tk = gains.schedule, gains.tank
    N0 = np.asarray(gains.N, dtype=float)
    Kb0 = np.asarray(gains.K_bar_R, dtype=float)
    on = sch.mode == "contact"
    N1 = np.asarray(sch.N_contact, dtype=float) if on and sch.N_contact is not None else N0
    Kb1 = (np.asarray(sch.K_bar_R_contact, dtype=float)
           if on and sch.K_bar_R_contact is not None else Kb0)
    rate = math.inf if sch.ramp_s == 0.0 else 1.0 / float(sch.ramp_s)
    return Impedance(int(on), N0, N1, Kb0, Kb1, float(gains.k_d), float(sch.contact_on_N),
                     float(sch.contact_off_N), rate, int(tk.enabled), float(tk.capacity_J),
                     float(tk.min_level_J), float(tk.harvest_fraction), float(tk.initial_J),
                     int(tk.enabled and tk.actuator_port and rotors_enabled))



@njit(cache=True, _nrt=False)
def blend_gains(imp: Impedance, s: float, N: np.ndarray, N_inv: np.ndarray,
                K_bar_R: np.ndarray, K_R: np.ndarray, tmp: np.ndarray) -> None:
    """The gains at blend ``s``: ``N``, ``N^-1``, ``K_bar_R`` and Remark 1's
    ``K_R = N^-1 (K_bar_R - k_d N) N^-1`` written in place. ``tmp``: (3, 3) scratch."""
    for i in range(3):
        for j in range(3):
            N[i, j] = (1.0 - s) * imp.N0[i, j] + s * imp.N1[i, j]
            K_bar_R[i, j] = (1.0 - s) * imp.Kb0[i, j] + s * imp.Kb1[i, j]
    inv3(N, N_inv)
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += N_inv[i, k] * (K_bar_R[k, j] - imp.k_d * N[k, j])
            tmp[i, j] = acc
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += tmp[i, k] * N_inv[k, j]
            K_R[i, j] = acc


@njit(cache=True, _nrt=False, inline="always")
def _kinetic_change(imp: Impedance, ds: float, eta_dot: np.ndarray) -> float:
    """``1/2 eta_dot^T (N(s + ds) - N(s)) eta_dot`` (J): linear in ``ds``."""
    acc = 0.0
    for i in range(3):
        for j in range(3):
            acc += eta_dot[i] * (imp.N1[i, j] - imp.N0[i, j]) * eta_dot[j]
    return 0.5 * ds * acc


@njit(cache=True, _nrt=False, inline="always")
def _spill(imp: Impedance, st: np.ndarray) -> None:
    """What the tank holds beyond its capacity is spilled (dissipated)."""
    if st[I_TANK] > imp.cap:
        st[I_SPILL] += st[I_TANK] - imp.cap
        st[I_TANK] = imp.cap


@njit(cache=True, _nrt=False)
def impedance_step(imp: Impedance, st: np.ndarray, f_ctrl: np.ndarray, eta_dot_seen: np.ndarray,
                   eta_dot_true: np.ndarray, p_diss_seen: float, dt: float) -> bool:
    """One control step of the schedule and the tank on the state ``st`` (IMP_WIDTH,):
    contact detection with hysteresis from the controller's force ``f_ctrl`` (3,), the
    blend step (scaled to what the tank can pay), the tank's harvest of ``beta p_diss_seen``
    over ``dt``, and the switching work on the true state. Returns True if the blend
    moved (the caller then rewrites the gains with :func:`blend_gains`)."""
    if imp.tank != 0:
        st[I_HARVEST] += imp.beta * p_diss_seen * dt
        st[I_TANK] += imp.beta * p_diss_seen * dt
        _spill(imp, st)
    if imp.mode == 0:
        return False
    f = math.sqrt(f_ctrl[0] ** 2 + f_ctrl[1] ** 2 + f_ctrl[2] ** 2)
    if st[I_CONTACT] == 0.0 and f > imp.on:
        st[I_CONTACT] = 1.0
    elif st[I_CONTACT] != 0.0 and f < imp.off:
        st[I_CONTACT] = 0.0
    s = st[I_S]
    target = st[I_CONTACT]
    ds = target - s
    lim = imp.rate * dt
    if ds > lim:
        ds = lim
    elif ds < -lim:
        ds = -lim
    if ds == 0.0:
        return False
    dh = _kinetic_change(imp, ds, eta_dot_seen)
    if imp.tank != 0:
        if dh > 0.0:
            room = st[I_TANK] - imp.t_min
            if room <= 0.0:
                return False
            if dh > room:                   # pay what the tank holds: a shorter step
                ds *= room / dh
                dh = room
            st[I_TANK] -= dh
            st[I_PAID] += dh
        else:
            st[I_TANK] -= dh
            st[I_REFUND] -= dh
            _spill(imp, st)
    st[I_WSWITCH] += _kinetic_change(imp, ds, eta_dot_true)
    st[I_S] = min(1.0, max(0.0, s + ds))
    return True


@njit(cache=True, _nrt=False)
def tank_actuator_port(imp: Impedance, st: np.ndarray, work: float) -> None:
    """Book the actuator port's metered work ``work`` (J, this control period) in the tank:
    pay it while the tank holds energy above ``T_min`` (the rest is unpaid), take back a
    negative work (what exceeds the capacity is spilled)."""
    if work > 0.0:
        pay = min(work, max(0.0, st[I_TANK] - imp.t_min))
        st[I_TANK] -= pay
        st[I_ACT_PAID] += pay
        st[I_ACT_UNPAID] += work - pay
    else:
        st[I_TANK] -= work
        st[I_ACT_REFUND] -= work
        _spill(imp, st)
