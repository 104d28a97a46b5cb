"""INDI: incremental nonlinear dynamic inversion of the attitude, toward IDA-PBC's target.

The target is the impedance of ``[idapbc]`` (:mod:`aphi.config.control`)::

    N eta_dd + K_bar_R eta_d + K_p (eta - eta*) = tau_ext            (target, = IDA-PBC (28))

so the angular acceleration it asks for is (Euler coordinates, then the body frame)::

    eta_dd_des   = N^-1 (-K_p (eta - eta*) - K_bar_R eta_d + tau_ext) + u_o,r
    omega_dot_des = T^-1 (eta_dd_des - T_dot omega)

INDI does not model the body: the plant ``J omega_dot = tau + tau_ext - omega x J omega``
holds at every instant, so one sample ago ``J omega_dot_f = tau_f + (the rest)_f``, and the
torque that changes the acceleration to ``omega_dot_des`` with the rest unchanged is::

    tau = tau_f + J (omega_dot_des - omega_dot_f)

with ``omega_dot_f`` the angular acceleration and ``tau_f`` the torque the rotors delivered,
both over the last control period and both through the *same* second-order low-pass
(synchronized: what the filter delays in one it delays in the other, so the increment is
consistent). The acceleration is the body rate's difference over the period, ``(omega_k -
omega_(k-1)) / dt``, and the torque is the one that acted over that period: on ideal actuators
the command held over it, so that on a rigid body ``J omega_dot_f - tau_f`` is exactly the
filtered rest (the identity the test checks); with the rotor model the mean of ``A Omega^2``
at its two ends, of the controller's motor model or the ESC telemetry. (The derivative state
of a filter driven by the rate itself is not that difference filtered: their mismatch grows
with ``cutoff * dt`` and costs the held inertia several percent.) The thrust is IDA-PBC's
(its translational impedance ``m_d``, ``k_bar_T``): INDI here acts on the attitude only.

What the rest of the loop means for INDI (docs: controllers): the energy monitor evaluates
the *target's* ``H_d`` and its ports along the true motion for any controller, so for INDI
its balance residual is how far the closed loop departs from the passive target, not a
passivity property of INDI; the IDA-PBC components of the log are IDA-PBC's at the same
measured state (the paper's input beside INDI's); the energy tank, the variable impedance,
the motor-lag compensation and the rotor-effectiveness estimation are IDA-PBC's and refused
(:meth:`aphi.config.models.AphiConfig.check_controller`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.linalg import expm

from aphi.config.models import AphiConfig
from aphi.control.idapbc import Controller
from aphi.control.laws import LawSpec
from aphi.control.tracker import SetPoint
from aphi.model.frames import euler_rate_matrix_dot, euler_rate_matrix_inv, matvec3

__all__ = [
    "INDI_WIDTH",
    "I_ALPHA",
    "I_OMEGA_PREV",
    "I_TAU",
    "I_TAU_HELD",
    "LAW",
    "Indi",
    "indi_record",
    "indi_target_acceleration",
    "indi_torque",
    "lowpass2_matrices",
    "lowpass2_step",
]

I_ALPHA, I_TAU, I_TAU_HELD, I_OMEGA_PREV = 0, 6, 12, 15
"""Slots of a vehicle's INDI state (``SimState.law``): the filter of the angular acceleration
(its output and the output's derivative, rad/s^2 and rad/s^3), the filter of the delivered
torque (N m, N m/s), the torque of the last period (the held command on ideal actuators, the
rotors' torque at the last step with the rotor model; N m), the body rate measured at the last
step (rad/s)."""
INDI_WIDTH = 18


class Indi(NamedTuple):
    """INDI's filter (one vehicle; a batch has a leading vehicle axis). Whether INDI flies is
    the loop's choice (``LoopParams.law``)."""

    Ad: np.ndarray  # (2, 2) the low-pass's state transition over one control period
    Bd: np.ndarray  # (2,) its input vector
    telemetry: int  # int: the delivered torque from the ESC telemetry (else the motor model)


def lowpass2_matrices(cutoff_hz: float, damping: float, dt: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)``: the exact zero-order-hold discretization over ``dt`` of the low-pass
    ``w^2 / (s^2 + 2 zeta w s + w^2)`` (``w = 2 pi cutoff_hz``) in the state ``[y, y_dot]``,
    so that the filter's output and its derivative come out of one state, synchronized.

    Parameters
    ----------
    cutoff_hz : float
        Natural frequency of the filter (Hz).
    damping : float
        Damping ratio ``zeta``.
    dt : float
        Sampling period (s).
    """
    E = _zoh_exponential(float(cutoff_hz), float(damping), float(dt))
    return np.ascontiguousarray(E[:2, :2]), np.ascontiguousarray(E[:2, 2])


@functools.lru_cache(maxsize=64)
def _zoh_exponential(cutoff_hz: float, damping: float, dt: float) -> np.ndarray:
    """The matrix exponential behind :func:`lowpass2_matrices`, once per filter (a batch of
    vehicles builds the same one for each; read-only)."""
    w = 2.0 * math.pi * cutoff_hz
    A = np.array([[0.0, 1.0], [-w * w, -2.0 * damping * w]])
    B = np.array([0.0, w * w])
    M = np.zeros((3, 3))
    M[:2, :2] = A * dt
    M[:2, 2] = B * dt
    E = expm(M)
    E.setflags(write=False)
    return E


def indi_record(cfg: AphiConfig) -> Indi:
    """The record of ``cfg.control`` (the filter built for the control period)."""
    ind = cfg.control.indi
    Ad, Bd = lowpass2_matrices(ind.filter_cutoff_hz, ind.filter_damping,
                               1.0 / cfg.rates.control_hz)
    return Indi(Ad, Bd, int(ind.rotor_speed_source == "telemetry"))


LAW = LawSpec("indi", Indi, indi_record, INDI_WIDTH,
              "The attitude by incremental nonlinear dynamic inversion toward IDA-PBC's target.",
              reads_motor_model=True)
"""INDI as the loop flies it (its stage: :func:`aphi.sim.laws.indi.indi_input`)."""


@njit(cache=True, _nrt=False)
def lowpass2_step(Ad: np.ndarray, Bd: np.ndarray, y: np.ndarray, y_dot: np.ndarray,
                  u: np.ndarray) -> None:
    """One period of the low-pass on each of the three axes: ``[y, y_dot] <- Ad [y, y_dot]
    + Bd u`` (in place)."""
    for j in range(3):
        a = Ad[0, 0] * y[j] + Ad[0, 1] * y_dot[j] + Bd[0] * u[j]
        b = Ad[1, 0] * y[j] + Ad[1, 1] * y_dot[j] + Bd[1] * u[j]
        y[j] = a
        y_dot[j] = b


@njit(cache=True, _nrt=False)
def indi_target_acceleration(c: Controller, eta: np.ndarray, eta_dot: np.ndarray,
                             tau_ext: np.ndarray, sp: SetPoint, out: np.ndarray) -> None:
    """``out = N^-1 (-K_p (eta - eta*) - K_bar_R eta_dot + tau_ext) + u_o,r``: the Euler
    acceleration of the target impedance of ``c`` (IDA-PBC's ``N``, ``K_p``, ``K_bar_R``)
    about the set point ``sp`` (rad/s^2)."""
    eta_star, u_o_r = sp.eta_star, sp.u_o[1:4]
    N_inv, K_p, K_bar_R = c.N_inv, c.K_p, c.K_bar_R
    e0, e1, e2 = eta[0] - eta_star[0], eta[1] - eta_star[1], eta[2] - eta_star[2]
    f0 = tau_ext[0] - (K_p[0, 0] * e0 + K_p[0, 1] * e1 + K_p[0, 2] * e2) - (
        K_bar_R[0, 0] * eta_dot[0] + K_bar_R[0, 1] * eta_dot[1] + K_bar_R[0, 2] * eta_dot[2])
    f1 = tau_ext[1] - (K_p[1, 0] * e0 + K_p[1, 1] * e1 + K_p[1, 2] * e2) - (
        K_bar_R[1, 0] * eta_dot[0] + K_bar_R[1, 1] * eta_dot[1] + K_bar_R[1, 2] * eta_dot[2])
    f2 = tau_ext[2] - (K_p[2, 0] * e0 + K_p[2, 1] * e1 + K_p[2, 2] * e2) - (
        K_bar_R[2, 0] * eta_dot[0] + K_bar_R[2, 1] * eta_dot[1] + K_bar_R[2, 2] * eta_dot[2])
    for j in range(3):
        out[j] = N_inv[j, 0] * f0 + N_inv[j, 1] * f1 + N_inv[j, 2] * f2 + u_o_r[j]


@njit(cache=True, _nrt=False)
def indi_torque(J: np.ndarray, eta: np.ndarray, eta_dot: np.ndarray, eta_dd_des: np.ndarray,
                omega_dot_f: np.ndarray, tau_f: np.ndarray, out: np.ndarray,
                tmp: np.ndarray) -> None:
    """``out = tau_f + J (omega_dot_des - omega_dot_f)`` (body, N m) with ``omega_dot_des =
    T^-1 (eta_dd_des - T_dot omega)``, ``omega = T^-1 eta_dot``. ``tmp``: scratch >= (8, 3);
    the caller guarantees a regular attitude."""
    Ti, Td = tmp[0:3], tmp[3:6]
    w, a = tmp[6], tmp[7]
    euler_rate_matrix_inv(eta, Ti)
    euler_rate_matrix_dot(eta, eta_dot, Td)
    matvec3(Ti, eta_dot, w)                 # omega
    matvec3(Td, w, a)
    for j in range(3):
        a[j] = eta_dd_des[j] - a[j]
    matvec3(Ti, a, w)                       # omega_dot_des (omega is no longer needed)
    for j in range(3):
        w[j] -= omega_dot_f[j]
    matvec3(J, w, a)
    for j in range(3):
        out[j] = tau_f[j] + a[j]
