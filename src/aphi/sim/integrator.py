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

__all__ = ["closed_loop_derivative", "rk4_step"]


@njit(cache=True)
def closed_loop_derivative(
    P: SimParams, i: int, t: float, x: np.ndarray, u: np.ndarray, u_o: np.ndarray,
    w: np.ndarray, out: np.ndarray,
) -> None:
    """``out = d/dt [x, E_in, E_diss, E_abs]``; ``w`` receives the true CoM wrench at ``t``."""
    R = np.empty((3, 3))
    rotation_zyx(x[6:9], R)
    scheduled_wrench(t, P.schedule[i], P.wrench_table[i], R, w)
    plant_derivative(x, u, w, P.m[i], P.g[i], P.J[i], P.J_inv[i], out)
    q_dot = np.empty(6)
    for j in range(3):
        q_dot[j] = out[j]
        q_dot[3 + j] = out[6 + j]
    b = np.empty(3)
    b[0], b[1], b[2] = R[0, 2], R[1, 2], R[2, 2]
    p_in = port_power(q_dot, b, w, u_o, P.m[i], P.m_d[i], P.N[i], P.N_inv[i])
    out[12] = p_in
    out[13] = desired_dissipation_power(b, q_dot, P.k_bar_T[i], P.K_bar_R[i])
    out[14] = abs(p_in)


@njit(cache=True)
def rk4_step(
    P: SimParams, i: int, t: float, dt: float, x: np.ndarray, u: np.ndarray,
    u_o: np.ndarray, work: np.ndarray,
) -> None:
    """Advance ``x`` in place by one classical RK4 step of length ``dt`` (s).

    ``work`` is a (6, NXS) scratch array (k1..k4, stage state, wrench)."""
    k1, k2, k3, k4, xs, w = work[0], work[1], work[2], work[3], work[4], work[5]
    closed_loop_derivative(P, i, t, x, u, u_o, w, k1)
    for j in range(NXS):
        xs[j] = x[j] + 0.5 * dt * k1[j]
    closed_loop_derivative(P, i, t + 0.5 * dt, xs, u, u_o, w, k2)
    for j in range(NXS):
        xs[j] = x[j] + 0.5 * dt * k2[j]
    closed_loop_derivative(P, i, t + 0.5 * dt, xs, u, u_o, w, k3)
    for j in range(NXS):
        xs[j] = x[j] + dt * k3[j]
    closed_loop_derivative(P, i, t + dt, xs, u, u_o, w, k4)
    for j in range(NXS):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
