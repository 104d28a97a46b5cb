"""The physical quadrotor plant, paper eqs. (6)-(7) with the physical Euler equation (derivations).

State ``x = [p_q (world, m), v = p_q_dot (world, m/s), eta (rad), omega (body, rad/s)]`` (12,).
Input ``u = [u_t (N, along -z_B), u_r (body, N m)]``; external wrench
``w_ext = [f_ext (world, N), tau_ext (body, about the CoM, N m)]``.

    m p_ddot     = -u_t R e3 + m g e3 + f_ext                       (6)
    M_qr w_dot   = -omega x (M_qr omega) + u_r + tau_ext            (7, physical sign; notes)
    eta_dot      = T(eta) omega                                     (7)
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi.model.frames import (
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    euler_trig,
)

__all__ = [
    "NX", "Body", "add_point_wrench", "apply_wrench_at_point", "body_record",
    "plant_acceleration", "plant_derivative", "plant_derivative_trig",
]

NX = 12
"""Length of the plant state vector."""


@njit(cache=True, _nrt=False, inline="always")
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
    plant_derivative_trig(x, euler_trig(x[6:9]), u, w_ext, Body(m, g, J, J_inv), out)


@njit(cache=True, _nrt=False, inline="always")
def plant_derivative_trig(
    x: np.ndarray,
    trig: tuple[float, float, float, float, float, float],
    u: np.ndarray,
    w_ext: np.ndarray,
    body: Body,
    out: np.ndarray,
) -> None:
    """:func:`plant_derivative` of the rigid body ``body`` with the attitude's sines and
    cosines given (``trig``, :func:`aphi.model.frames.euler_trig` of ``x[6:9]``), for a
    caller that has them.

    Written in scalars (no temporaries are allocated): this is the innermost kernel of RK4."""
    m, g, J, J_inv = body.m, body.g, body.J, body.J_inv
    cf, sf, ct, st, cp, sp = trig
    # R e3, the thrust axis (third column of R = Rz Ry Rx)
    b0 = cp * st * cf + sp * sf
    b1 = sp * st * cf - cp * sf
    b2 = ct * cf
    ut = u[0]
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = (-ut * b0 + w_ext[0]) / m
    out[4] = (-ut * b1 + w_ext[1]) / m
    out[5] = (-ut * b2 + w_ext[2]) / m + g
    w0, w1, w2 = x[9], x[10], x[11]
    # eta_dot = T omega
    tt = st / ct
    out[6] = w0 + sf * tt * w1 + cf * tt * w2
    out[7] = cf * w1 - sf * w2
    out[8] = (sf * w1 + cf * w2) / ct
    # M_qr omega_dot = -omega x (M_qr omega) + u_r + tau_ext
    h0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    h1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    h2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    r0 = -(w1 * h2 - w2 * h1) + u[1] + w_ext[3]
    r1 = -(w2 * h0 - w0 * h2) + u[2] + w_ext[4]
    r2 = -(w0 * h1 - w1 * h0) + u[3] + w_ext[5]
    for i in range(3):
        out[9 + i] = J_inv[i, 0] * r0 + J_inv[i, 1] * r1 + J_inv[i, 2] * r2


class Body(NamedTuple):
    """The plant's rigid body (one vehicle; a batch has a leading vehicle axis)."""

    m: float        # kg
    g: float        # m/s^2, along +z (NED)
    J: np.ndarray   # (3, 3) M_qr, kg m^2, body
    J_inv: np.ndarray  # (3, 3)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Body:
        """The record of ``cfg.vehicle`` (the scenario adds nothing)."""
        return body_record(cfg.vehicle)


def body_record(vehicle: Any) -> Body:
    """The record of a :class:`~aphi.config.models.VehicleConfig`."""
    J = np.asarray(vehicle.M_qr, dtype=float)
    return Body(float(vehicle.m), float(vehicle.g), J, np.linalg.inv(J))


@njit(cache=True, _nrt=False)
def plant_acceleration(body: Body, q_dot: np.ndarray, eta: np.ndarray, u: np.ndarray,
                       w_ext: np.ndarray, tmp: np.ndarray, xx: np.ndarray, out: np.ndarray
                       ) -> None:
    """``out = q_ddot = [p_ddot, eta_ddot]`` of the plant (6)-(7) of ``body`` under the input
    ``u = [u_t, u_r body]`` and the wrench ``w_ext = [f world, tau body]``, in the
    coordinates ``q = [p, eta]`` (``q_dot = [p_dot, eta_dot]``): :func:`plant_derivative` at
    ``omega = T^-1 eta_dot`` gives ``p_ddot`` and ``omega_dot``, then ``eta_ddot = T
    omega_dot + T_dot omega``. Scratch: ``tmp`` (9, 3), ``xx`` (2, >= NX)."""
    x, xd = xx[0], xx[1]
    T, T_inv, T_dot = tmp[0:3], tmp[3:6], tmp[6:9]
    euler_rate_matrix(eta, T)
    euler_rate_matrix_inv(eta, T_inv)
    euler_rate_matrix_dot(eta, q_dot[3:6], T_dot)
    for i in range(3):
        x[i] = 0.0
        x[3 + i] = q_dot[i]
        x[6 + i] = eta[i]
        x[9 + i] = T_inv[i, 0] * q_dot[3] + T_inv[i, 1] * q_dot[4] + T_inv[i, 2] * q_dot[5]
    plant_derivative(x, u, w_ext, body.m, body.g, body.J, body.J_inv, xd)
    for i in range(3):
        out[i] = xd[3 + i]
        out[3 + i] = (T[i, 0] * xd[9] + T[i, 1] * xd[10] + T[i, 2] * xd[11]
                      + T_dot[i, 0] * x[9] + T_dot[i, 1] * x[10] + T_dot[i, 2] * x[11])


@njit(cache=True, _nrt=False)
def add_point_wrench(f: tuple[float, float, float], tau: tuple[float, float, float],
                     r_body: np.ndarray, R: np.ndarray, out: np.ndarray) -> None:
    """Accumulate into ``out = [f_ext world, tau_ext body]`` the CoM wrench of a force
    ``f = (fx, fy, fz)`` (world, N) acting at ``r_body`` (m, body frame, from the CoM) plus a
    pure torque ``tau = (tx, ty, tz)`` (world, N m): ``f_ext += f``,
    ``tau_ext += r x (R^T f) + R^T tau``.
    """
    fx, fy, fz = f
    tx, ty, tz = tau
    fb0 = R[0, 0] * fx + R[1, 0] * fy + R[2, 0] * fz
    fb1 = R[0, 1] * fx + R[1, 1] * fy + R[2, 1] * fz
    fb2 = R[0, 2] * fx + R[1, 2] * fy + R[2, 2] * fz
    out[0] += fx
    out[1] += fy
    out[2] += fz
    out[3] += r_body[1] * fb2 - r_body[2] * fb1 + R[0, 0] * tx + R[1, 0] * ty + R[2, 0] * tz
    out[4] += r_body[2] * fb0 - r_body[0] * fb2 + R[0, 1] * tx + R[1, 1] * ty + R[2, 1] * tz
    out[5] += r_body[0] * fb1 - r_body[1] * fb0 + R[0, 2] * tx + R[1, 2] * ty + R[2, 2] * tz


@njit(cache=True, _nrt=False)
def apply_wrench_at_point(
    f_world: np.ndarray,
    tau_world: np.ndarray,
    r_body: np.ndarray,
    R: np.ndarray,
    out: np.ndarray,
) -> None:
    """Array form of :func:`add_point_wrench`."""
    add_point_wrench((f_world[0], f_world[1], f_world[2]),
                     (tau_world[0], tau_world[1], tau_world[2]), r_body, R, out)
