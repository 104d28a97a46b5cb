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
"""

from __future__ import annotations

import numpy as np

from aphi._validation import as_vector
from aphi.config.models import IdaPbcConfig, VehicleConfig
from aphi.model.frames import check_attitude
from aphi.model.port_hamiltonian import thrust_axis

__all__ = ["damping_injection_disturbance", "energy_shaping_disturbance",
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
