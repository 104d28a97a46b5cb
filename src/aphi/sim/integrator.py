"""Fixed-step RK4 of the physical plant under a held input, with the energy quadratures.

The integrated state is ``[plant x (12), E_in, E_diss, E_abs]``: the energy supplied through
the ports of Proposition 2, the energy dissipated by ``R_d`` and the integral of the absolute
supplied power, all along the *true* motion and the *true* external wrench, so that
``H_d(t) - H_d(0) = E_in - E_diss + W_ref + residual`` where ``W_ref`` is the work of the
moving set point and the residual is what the sampled controller (zero-order hold) and any
mismatch between the controller's and the plant's wrench add.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aphi.control.idapbc import port_power
from aphi.model.frames import rotation_zyx
from aphi.model.plant import plant_derivative
from aphi.model.port_hamiltonian import desired_dissipation_power
from aphi.sim.disturbances import scheduled_wrench
from aphi.sim.params import NXS, SimParams

__all__ = ["WORK_ROWS", "closed_loop_derivative", "rk4_step"]


@njit(cache=True)
def closed_loop_derivative(
    P: SimParams, i: int, t: float, x: np.ndarray, u: np.ndarray, u_o: np.ndarray,
    w: np.ndarray, out: np.ndarray, R: np.ndarray, tmp: np.ndarray,
) -> None:
    """``out = d/dt [x, E_in, E_diss, E_abs]``; ``w`` receives the true CoM wrench at ``t``.

    ``R`` (3, 3) and ``tmp`` (>= (8, 6)) are caller-owned scratch (nothing is allocated).
    On return ``tmp[6]`` holds the wrench applied at the tool tip ``[f world, tau world]``."""
    rotation_zyx(x[6:9], R)
    scheduled_wrench(t, P.schedule[i], P.wrench_table[i], R, w, tmp[6])
    plant_derivative(x, u, w, P.m[i], P.g[i], P.J[i], P.J_inv[i], out)
    q_dot = tmp[5]
    b = tmp[7, :3]
    for j in range(3):
        q_dot[j] = out[j]
        q_dot[3 + j] = out[6 + j]
        b[j] = R[j, 2]
    p_in = port_power(q_dot, b, w, u_o, P.m[i], P.m_d[i], P.N[i], P.N_inv[i], tmp)
    out[12] = p_in
    out[13] = desired_dissipation_power(b, q_dot, P.k_bar_T[i], P.K_bar_R[i])
    out[14] = abs(p_in)


WORK_ROWS = 14
"""Rows of the (WORK_ROWS, NXS) scratch of :func:`rk4_step`."""


@njit(cache=True)
def rk4_step(
    P: SimParams, i: int, t: float, dt: float, x: np.ndarray, u: np.ndarray,
    u_o: np.ndarray, work: np.ndarray, R: np.ndarray,
) -> None:
    """Advance ``x`` in place by one classical RK4 step of length ``dt`` (s).

    ``work`` is a (WORK_ROWS, NXS) scratch (k1..k4, stage state, wrench, derivative scratch)
    and ``R`` a (3, 3) scratch; nothing is allocated."""
    k1, k2, k3, k4, xs, w = work[0], work[1], work[2], work[3], work[4], work[5]
    tmp = work[6:14, :6]
    closed_loop_derivative(P, i, t, x, u, u_o, w, k1, R, tmp)
    for j in range(NXS):
        xs[j] = x[j] + 0.5 * dt * k1[j]
    closed_loop_derivative(P, i, t + 0.5 * dt, xs, u, u_o, w, k2, R, tmp)
    for j in range(NXS):
        xs[j] = x[j] + 0.5 * dt * k2[j]
    closed_loop_derivative(P, i, t + 0.5 * dt, xs, u, u_o, w, k3, R, tmp)
    for j in range(NXS):
        xs[j] = x[j] + dt * k3[j]
    closed_loop_derivative(P, i, t + dt, xs, u, u_o, w, k4, R, tmp)
    for j in range(NXS):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
