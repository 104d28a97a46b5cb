"""The physical quadrotor plant, paper eqs. (6)-(7) with the physical Euler equation (notes).

State ``x = [p_q (world, m), v = p_q_dot (world, m/s), eta (rad), omega (body, rad/s)]`` (12,).
Input ``u = [u_t (N, along -z_B), u_r (body, N m)]``; external wrench
``w_ext = [f_ext (world, N), tau_ext (body, about the CoM, N m)]``.

    m p_ddot     = -u_t R e3 + m g e3 + f_ext                       (6)
    M_qr w_dot   = -omega x (M_qr omega) + u_r + tau_ext            (7, physical sign; notes)
    eta_dot      = T(eta) omega                                     (7)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aphi.model.frames import cross, euler_rate_matrix, matvec3, rotation_zyx

__all__ = ["NX", "apply_wrench_at_point", "plant_derivative"]

NX = 12
"""Length of the plant state vector."""


@njit(cache=True)
def plant_derivative(
    x: np.ndarray,
    u: np.ndarray,
    w_ext: np.ndarray,
    m: float,
    g: float,
    J: np.ndarray,
    J_inv: np.ndarray,
    out: np.ndarray,
) -> None:
    """``out = dx/dt`` of eqs. (6)-(7) (first 12 entries of ``out`` are written)."""
    R = np.empty((3, 3))
    T = np.empty((3, 3))
    eta = x[6:9]
    w = x[9:12]
    rotation_zyx(eta, R)
    euler_rate_matrix(eta, T)
    ut = u[0]
    for i in range(3):
        out[i] = x[3 + i]
        out[3 + i] = (-ut * R[i, 2] + w_ext[i]) / m
    out[5] += g
    for i in range(3):
        out[6 + i] = T[i, 0] * w[0] + T[i, 1] * w[1] + T[i, 2] * w[2]
    Jw = np.empty(3)
    matvec3(J, w, Jw)
    gyro = np.empty(3)
    cross(w, Jw, gyro)
    rhs = np.empty(3)
    for i in range(3):
        rhs[i] = -gyro[i] + u[1 + i] + w_ext[3 + i]
    for i in range(3):
        out[9 + i] = J_inv[i, 0] * rhs[0] + J_inv[i, 1] * rhs[1] + J_inv[i, 2] * rhs[2]


@njit(cache=True)
def apply_wrench_at_point(
    f_world: np.ndarray,
    tau_world: np.ndarray,
    r_body: np.ndarray,
    R: np.ndarray,
    out: np.ndarray,
) -> None:
    """Accumulate into ``out = [f_ext world, tau_ext body]`` the CoM wrench of a force
    ``f_world`` (N) acting at ``r_body`` (m, body frame, from the CoM) plus a pure torque
    ``tau_world`` (N m): ``f_ext += f``, ``tau_ext += r x (R^T f) + R^T tau``."""
    fb = np.empty(3)
    tb = np.empty(3)
    for i in range(3):
        fb[i] = R[0, i] * f_world[0] + R[1, i] * f_world[1] + R[2, i] * f_world[2]
        tb[i] = R[0, i] * tau_world[0] + R[1, i] * tau_world[1] + R[2, i] * tau_world[2]
    rxf = np.empty(3)
    cross(r_body, fb, rxf)
    for i in range(3):
        out[i] += f_world[i]
        out[3 + i] += rxf[i] + tb[i]
