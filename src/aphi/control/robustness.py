"""Disturbance wrenches that measurement noise creates in the IDA-PBC loop (paper Sec. 2.4).

Each is the wrench the noisy component adds to the target dynamics,
``w = M_d M^-1 G(eta) (u~ - u)`` (``eta`` the true attitude), in closed form:

* energy shaping (43): ``w_es = [0, -K_p eta_N]`` — a torque only, bounded by ``K_p eta_N``;
* damping injection (48, corrected in the notes):
  ``w_di = [-k_T (m_d/m)^2 R e3 (e3^T R~^T p_dot~ - e3^T R^T p_dot),  -N K_R N eta_dot_N]``
  — its force vanishes as ``k_T -> 0``;
* wrench compensation (53)-(55): ``w_co = [D R e3 (e3^T R~^T f~ - e3^T R^T f),
  (I - N) tau_N]`` with ``D = (m - m_d)/m`` — (53) is the case ``eta~ = eta``, (54) the case
  ``w~ = w``; the force vanishes at ``m_d = m``. (The printed (55) drops the ``R~^T f_N``
  cross term; this is the exact expression.)

Here ``~`` marks the noisy measurement: ``q~ = q + q_N``, ``w~ = w + w_N`` (34), (51).

**The torque part of (53)-(55) is not the closed-loop effect.** ``(I - N) tau_N`` is what the
noisy torque does through the wrench compensation ``u_w`` alone, i.e. to the pre-compensated
system (9). The same measured torque also enters the pre-compensation (8) through
``(I - T M_qr^-1) tau~``. Applied to the physical plant (7), the pre-compensated Euler
acceleration is ``eta_dd = -k_d eta_d + u_r_bar + tau~ - T M_qr^-1 tau_N`` and ``u_r_bar``
holds ``(N^-1 - I) tau~``, so the closed loop (28) becomes

    N eta_dd = -K_p (eta - eta*) - K_bar_R eta_d + tau_ext + N u_o,r + (I - N T M_qr^-1) tau_N

(:func:`closed_loop_torque_noise`). It vanishes when ``N T = M_qr`` (the physical inertia is
kept) and, at hover with ``N = 0.008`` and ``M_qr,yy = 0.0172``, is about half of the printed
``(I - N) tau_N``. :func:`target_rotational_residual` measures the left side minus the target on
the physical plant, which is how the tests and the ``robustness`` experiment check it.
"""

from __future__ import annotations

import numpy as np

from aphi._validation import as_vector
from aphi.config.models import IdaPbcConfig, VehicleConfig
from aphi.model.frames import check_attitude, euler_rate_matrix, euler_rate_matrix_dot
from aphi.model.plant import plant_derivative
from aphi.model.port_hamiltonian import thrust_axis

__all__ = ["closed_loop_torque_noise", "damping_injection_disturbance",
           "energy_shaping_disturbance", "target_rotational_residual",
           "wrench_compensation_disturbance"]


def _b(eta: np.ndarray) -> np.ndarray:
    b = np.empty(3)
    thrust_axis(np.ascontiguousarray(eta, dtype=float), b)
    return b


def energy_shaping_disturbance(eta_noise: np.ndarray, gains: IdaPbcConfig) -> np.ndarray:
    """(43): ``[0, -K_p eta_N]`` (6,): force world (N), torque-like (N m)."""
    eta_noise = as_vector("eta_noise", eta_noise, 3)
    return np.r_[np.zeros(3), -np.asarray(gains.K_p) @ eta_noise]


def damping_injection_disturbance(
    q: np.ndarray, q_dot: np.ndarray, q_meas: np.ndarray, q_dot_meas: np.ndarray,
    vehicle: VehicleConfig, gains: IdaPbcConfig,
) -> np.ndarray:
    """(48, corrected): the damping-injection disturbance for the true ``(q, q_dot)`` and the
    measured ``(q~, q_dot~)``."""
    q, q_dot = as_vector("q", q, 6), as_vector("q_dot", q_dot, 6)
    qm, qdm = as_vector("q_meas", q_meas, 6), as_vector("q_dot_meas", q_dot_meas, 6)
    check_attitude(q[3:6], "q[3:6]")
    check_attitude(qm[3:6], "q_meas[3:6]")
    m, md = float(vehicle.m), float(gains.m_d)
    b, bm = _b(q[3:6]), _b(qm[3:6])
    kT = gains.k_T(m)
    N = np.asarray(gains.N)
    force = -kT * (md / m) ** 2 * b * (bm @ qdm[:3] - b @ q_dot[:3])
    torque = -N @ gains.K_R @ N @ (qdm[3:6] - q_dot[3:6])
    return np.r_[force, torque]


def wrench_compensation_disturbance(
    eta: np.ndarray, eta_meas: np.ndarray, w: np.ndarray, w_meas: np.ndarray,
    vehicle: VehicleConfig, gains: IdaPbcConfig,
) -> np.ndarray:
    """(53)-(55): the wrench-compensation disturbance for the true ``(eta, w)`` and the
    measured ``(eta~, w~)``."""
    eta, etam = as_vector("eta", eta, 3), as_vector("eta_meas", eta_meas, 3)
    w, wm = as_vector("w", w, 6), as_vector("w_meas", w_meas, 6)
    check_attitude(eta, "eta")
    check_attitude(etam, "eta_meas")
    D = (float(vehicle.m) - float(gains.m_d)) / float(vehicle.m)
    b, bm = _b(eta), _b(etam)
    force = D * b * (bm @ wm[:3] - b @ w[:3])
    torque = (np.eye(3) - np.asarray(gains.N)) @ (wm[3:] - w[3:])
    return np.r_[force, torque]


def closed_loop_torque_noise(eta: np.ndarray, tau_noise: np.ndarray, vehicle: VehicleConfig,
                             gains: IdaPbcConfig) -> np.ndarray:
    """``(I - N T(eta) M_qr^-1) tau_N`` (3,): the torque a noise ``tau_N`` on the measured
    torque adds to ``N eta_dd`` of the closed loop on the physical plant (module docstring;
    the printed (53)-(55) give ``(I - N) tau_N``, the effect through ``u_w`` alone)."""
    eta = as_vector("eta", eta, 3)
    tau_noise = as_vector("tau_noise", tau_noise, 3)
    check_attitude(eta, "eta")
    T = np.empty((3, 3))
    euler_rate_matrix(eta, T)
    N = np.asarray(gains.N, dtype=float)
    J = np.asarray(vehicle.M_qr, dtype=float)
    return np.asarray(tau_noise - N @ T @ np.linalg.solve(J, tau_noise))


def target_rotational_residual(x: np.ndarray, u: np.ndarray, w_ext: np.ndarray,
                               eta_star: np.ndarray, u_o: np.ndarray, vehicle: VehicleConfig,
                               gains: IdaPbcConfig) -> np.ndarray:
    """How far the physical plant's rotation is from the target dynamics (28) at one instant
    (3, N m): ``N eta_dd + K_p (eta - eta*) + K_bar_R eta_d - tau_ext - N u_o,r``, with
    ``eta_dd = Tdot omega + T omega_dot`` of the plant (6)-(7) under the applied input ``u``
    and the true external wrench ``w_ext``. Zero for the exact controller with exact
    signals; the disturbance that noisy signals add otherwise.

    ``x``: plant state ``[p, v, eta, omega]`` (12,); ``u``: ``[u_t, u_r body]``; ``u_o``:
    ``[u_o,t, u_o,r]`` of the tracker."""
    x = as_vector("x", x, 12)
    u, w_ext = as_vector("u", u, 4), as_vector("w_ext", w_ext, 6)
    eta_star, u_o = as_vector("eta_star", eta_star, 3), as_vector("u_o", u_o, 4)
    check_attitude(x[6:9], "x[6:9]")
    J = np.ascontiguousarray(vehicle.M_qr, dtype=float)
    dx = np.empty(12)
    plant_derivative(x, u, w_ext, float(vehicle.m), float(vehicle.g), J, np.linalg.inv(J), dx)
    T, Td = np.empty((3, 3)), np.empty((3, 3))
    euler_rate_matrix(x[6:9], T)
    eta_dot = dx[6:9].copy()
    euler_rate_matrix_dot(x[6:9], eta_dot, Td)
    eta_dd = Td @ x[9:12] + T @ dx[9:12]
    N = np.asarray(gains.N, dtype=float)
    return np.asarray(N @ eta_dd + np.asarray(gains.K_p) @ (x[6:9] - eta_star)
                      + np.asarray(gains.K_bar_R) @ eta_dot - w_ext[3:] - N @ u_o[1:])
