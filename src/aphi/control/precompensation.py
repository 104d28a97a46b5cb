"""Exact pre-compensation, paper eq. (8) as corrected in the notes.

Goal (9): ``eta_ddot = -k_d eta_dot + u_r_bar + tau_ext`` for every attitude. The printed
torque term ``(I - M_qr^-1) tau_ext`` only gives (9) at ``T = I`` (hover), and
``T Tdot^-1`` must be read as ``T d/dt(T^-1) = -Tdot T^-1``. The exact law is

    u_r = M_qr T^-1 [ -k_d eta_dot + u_r_bar - Tdot omega + (I - T M_qr^-1) tau_ext ]
          + omega x (M_qr omega),          omega = T^-1 eta_dot.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aphi.model.frames import (
    cross,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    matvec3,
)
from aphi.model.plant import Body

__all__ = ["precompensation"]


@njit(cache=True, _nrt=False)
def precompensation(body: Body, k_d: float, eta: np.ndarray, eta_dot: np.ndarray,
                    u_r_bar: np.ndarray, tau_ext: np.ndarray, out: np.ndarray,
                    tmp: np.ndarray) -> None:
    """Body torque ``u_r`` (N m) that turns (7) into (9) given the PH input ``u_r_bar``,
    for the controller's model of the body (its inertia ``body.J``) and damping ``k_d``.

    ``tau_ext`` is the external torque about the CoM in the body frame (N m) that the
    controller believes acts (the measured/estimated one). Caller guarantees a regular attitude.
    ``tmp``: scratch >= (12, 6), nothing is allocated.
    """
    J, J_inv = body.J, body.J_inv
    T, Ti, Td = tmp[0:3, 0:3], tmp[3:6, 0:3], tmp[6:9, 0:3]
    w, a, b = tmp[9, 0:3], tmp[9, 3:6], tmp[10, 0:3]
    v, Jw, gyro = tmp[10, 3:6], tmp[11, 0:3], tmp[11, 3:6]
    euler_rate_matrix(eta, T)
    euler_rate_matrix_inv(eta, Ti)
    euler_rate_matrix_dot(eta, eta_dot, Td)
    matvec3(Ti, eta_dot, w)               # omega = T^-1 eta_dot
    matvec3(J_inv, tau_ext, a)
    matvec3(T, a, b)                      # T M_qr^-1 tau_ext
    matvec3(Td, w, a)                     # Tdot omega
    for i in range(3):
        v[i] = -k_d * eta_dot[i] + u_r_bar[i] - a[i] + tau_ext[i] - b[i]
    matvec3(Ti, v, b)
    matvec3(J, b, a)                      # M_qr T^-1 [...]
    matvec3(J, w, Jw)
    cross(w, Jw, gyro)
    for i in range(3):
        out[i] = a[i] + gyro[i]
