"""Port-Hamiltonian form of the pre-compensated quadrotor, paper eqs. (10)-(12), (15)-(16).

Coordinates ``q = [p_q, eta]``, ``q_dot = [p_q_dot, eta_dot]``, momenta ``p = M q_dot`` and
``p_bar = M_d q_dot``. With the corrections of the notes:

* ``M = diag(m I3, I3)`` (after (8) the rotational inertia in Euler coordinates is 1),
* ``R = diag(0_3, k_d I3)`` (the printed ``k_d I6`` would damp translation, which (6) lacks),
* ``G = [[-R e3, 0], [0, I3]]`` (6x4), ``G+ = (G^T G)^-1 G^T``,
* ``M_d = diag(m_d I3, N)``, ``R_d = diag(k_bar_T P, K_bar_R)``, ``P = R e3 e3^T R^T``,
* ``H = 1/2 p^T M^-1 p - m g q3``, ``H_d = 1/2 p_bar^T M_d^-1 p_bar + V_d``,
  ``V_d = -m_d g q3 + 1/2 eta_e^T K_p eta_e``, ``eta_e = eta - eta*`` (21)-(22).

Each block operator is implemented once, as a compiled kernel that applies it to a vector
(``*_apply``); the dense matrices used by analysis and tests are built by applying those
kernels to unit vectors, so there is one implementation of each equation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "desired_dissipation_matrix",
    "desired_dissipation_power",
    "desired_hamiltonian",
    "desired_hamiltonian_grad_q",
    "desired_inertia_apply",
    "desired_inertia_inv_apply",
    "desired_inertia_matrix",
    "desired_potential",
    "dissipation_matrix",
    "hamiltonian",
    "hamiltonian_grad_q",
    "inertia_apply",
    "inertia_inv_apply",
    "inertia_matrix",
    "input_map",
    "input_map_pinv",
    "input_map_transpose",
    "input_matrix",
    "input_matrix_pinv",
    "thrust_axis",
]


@njit(cache=True, _nrt=False)
def thrust_axis(eta: np.ndarray, out: np.ndarray) -> None:
    """``R(eta) e3``: the body z axis in world components (thrust acts along ``-R e3``); the
    third column of :func:`aphi.model.frames.rotation_zyx`."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    cp, sp = math.cos(eta[2]), math.sin(eta[2])
    out[0] = cp * st * cf + sp * sf
    out[1] = sp * st * cf - cp * sf
    out[2] = ct * cf


@njit(cache=True, _nrt=False)
def input_map(b: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    """``G u`` of (12) with ``b = R e3``: ``[-b u_t, u_r]`` (6,)."""
    for i in range(3):
        out[i] = -b[i] * u[0]
        out[3 + i] = u[1 + i]


@njit(cache=True, _nrt=False)
def input_map_transpose(b: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``G^T x``: ``[-b . x_p, x_r]`` (4,)."""
    out[0] = -(b[0] * x[0] + b[1] * x[1] + b[2] * x[2])
    for i in range(3):
        out[1 + i] = x[3 + i]


@njit(cache=True, _nrt=False)
def input_map_pinv(b: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``G+ x = (G^T G)^-1 G^T x``; ``G^T G = diag(|b|^2, I3)`` (so ``G+ = G^T``, eq. 33)."""
    input_map_transpose(b, x, out)
    out[0] /= b[0] * b[0] + b[1] * b[1] + b[2] * b[2]


@njit(cache=True, _nrt=False)
def inertia_apply(m: float, x: np.ndarray, out: np.ndarray) -> None:
    """``M x`` with ``M = diag(m I3, I3)`` (derivations, eq. 10)."""
    for i in range(3):
        out[i] = m * x[i]
        out[3 + i] = x[3 + i]


@njit(cache=True, _nrt=False)
def inertia_inv_apply(m: float, x: np.ndarray, out: np.ndarray) -> None:
    """``M^-1 x``."""
    for i in range(3):
        out[i] = x[i] / m
        out[3 + i] = x[3 + i]


@njit(cache=True, _nrt=False)
def desired_inertia_apply(m_d: float, N: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``M_d x`` with ``M_d = diag(m_d I3, N)`` (eq. 15)."""
    for i in range(3):
        out[i] = m_d * x[i]
        out[3 + i] = N[i, 0] * x[3] + N[i, 1] * x[4] + N[i, 2] * x[5]


@njit(cache=True, _nrt=False)
def desired_inertia_inv_apply(
    m_d: float, N_inv: np.ndarray, x: np.ndarray, out: np.ndarray
) -> None:
    """``M_d^-1 x`` (``N_inv = N^-1`` precomputed)."""
    for i in range(3):
        out[i] = x[i] / m_d
        out[3 + i] = N_inv[i, 0] * x[3] + N_inv[i, 1] * x[4] + N_inv[i, 2] * x[5]


@njit(cache=True, _nrt=False)
def hamiltonian(q: np.ndarray, p: np.ndarray, m: float, g: float) -> float:
    """``H = 1/2 p^T M^-1 p - m g q3`` (11), J."""
    kin = 0.0
    for i in range(3):
        kin += p[i] * p[i] / m + p[3 + i] * p[3 + i]
    return 0.5 * kin - m * g * q[2]


@njit(cache=True, _nrt=False)
def hamiltonian_grad_q(m: float, g: float, out: np.ndarray) -> None:
    """``dH/dq = [0, 0, -m g, 0, 0, 0]``."""
    out[:] = 0.0
    out[2] = -m * g


@njit(cache=True, _nrt=False)
def desired_potential(
    q: np.ndarray, eta_star: np.ndarray, m_d: float, g: float, K_p: np.ndarray
) -> float:
    """``V_d = -m_d g q3 + 1/2 eta_e^T K_p eta_e`` (21)-(22), J."""
    v = 0.0
    for i in range(3):
        ei = q[3 + i] - eta_star[i]
        for j in range(3):
            v += ei * K_p[i, j] * (q[3 + j] - eta_star[j])
    return 0.5 * v - m_d * g * q[2]


@njit(cache=True, _nrt=False)
def desired_hamiltonian(
    q: np.ndarray,
    q_dot: np.ndarray,
    eta_star: np.ndarray,
    m_d: float,
    N: np.ndarray,
    K_p: np.ndarray,
    g: float,
) -> float:
    """``H_d = 1/2 q_dot^T M_d q_dot + V_d(q)`` (16) with ``p_bar = M_d q_dot``, J."""
    kin = 0.0
    for i in range(3):
        kin += m_d * q_dot[i] * q_dot[i]
        for j in range(3):
            kin += q_dot[3 + i] * N[i, j] * q_dot[3 + j]
    return 0.5 * kin + desired_potential(q, eta_star, m_d, g, K_p)


@njit(cache=True, _nrt=False)
def desired_hamiltonian_grad_q(
    q: np.ndarray, eta_star: np.ndarray, m_d: float, g: float, K_p: np.ndarray, out: np.ndarray
) -> None:
    """``dH_d/dq = [0, 0, -m_d g, K_p eta_e]``; ``dH_d/dp_bar = q_dot``."""
    out[0] = 0.0
    out[1] = 0.0
    out[2] = -m_d * g
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += K_p[i, j] * (q[3 + j] - eta_star[j])
        out[3 + i] = s


@njit(cache=True, _nrt=False, inline="always")
def desired_dissipation_power(
    b: np.ndarray, q_dot: np.ndarray, k_bar_T: float, K_bar_R: np.ndarray
) -> float:
    """``q_dot^T R_d q_dot = k_bar_T (b . p_dot)^2 + eta_dot^T K_bar_R eta_dot``, W."""
    bp = b[0] * q_dot[0] + b[1] * q_dot[1] + b[2] * q_dot[2]
    s = k_bar_T * bp * bp
    for i in range(3):
        for j in range(3):
            s += q_dot[3 + i] * K_bar_R[i, j] * q_dot[3 + j]
    return s


# --- dense matrices for analysis and tests, built from the operators above -------------


def _matrix_of(apply, n_in: int, n_out: int) -> np.ndarray:
    out = np.zeros((n_out, n_in))
    e = np.zeros(n_in)
    col = np.zeros(n_out)
    for j in range(n_in):
        e[:] = 0.0
        e[j] = 1.0
        apply(e, col)
        out[:, j] = col
    return out


def _b(eta: np.ndarray) -> np.ndarray:
    b = np.empty(3)
    thrust_axis(np.asarray(eta, dtype=np.float64), b)
    return b


def inertia_matrix(m: float) -> np.ndarray:
    """``M = diag(m I3, I3)`` (6x6)."""
    return _matrix_of(lambda x, o: inertia_apply(m, x, o), 6, 6)


def desired_inertia_matrix(m_d: float, N: np.ndarray) -> np.ndarray:
    """``M_d = diag(m_d I3, N)`` (6x6)."""
    Nf = np.asarray(N, dtype=np.float64)
    return _matrix_of(lambda x, o: desired_inertia_apply(m_d, Nf, x, o), 6, 6)


def input_matrix(eta: np.ndarray) -> np.ndarray:
    """``G(eta)`` of (12) (6x4)."""
    b = _b(eta)
    return _matrix_of(lambda x, o: input_map(b, x, o), 4, 6)


def input_matrix_pinv(eta: np.ndarray) -> np.ndarray:
    """``G+(eta) = (G^T G)^-1 G^T`` (4x6), eq. (33)."""
    b = _b(eta)
    return _matrix_of(lambda x, o: input_map_pinv(b, x, o), 6, 4)


def dissipation_matrix(k_d: float) -> np.ndarray:
    """``R = diag(0_3, k_d I3)`` (derivations: the printed ``k_d I`` is wrong)."""
    return np.diag([0.0, 0.0, 0.0, k_d, k_d, k_d])


def desired_dissipation_matrix(eta: np.ndarray, k_bar_T: float, K_bar_R: np.ndarray) -> np.ndarray:
    """``R_d = diag(k_bar_T R e3 e3^T R^T, K_bar_R)`` (derivations, Remark 1), PSD in translation.

    Built by polarization of :func:`desired_dissipation_power`, its one implementation.
    """
    b = _b(eta)
    Kb = np.asarray(K_bar_R, dtype=np.float64)
    Kb = 0.5 * (Kb + Kb.T)
    eye = np.eye(6)

    def power(v: np.ndarray) -> float:
        return float(desired_dissipation_power(b, v, k_bar_T, Kb))

    diag = np.array([power(eye[i]) for i in range(6)])
    out = np.diag(diag)
    for i in range(6):
        for j in range(i + 1, 6):
            out[i, j] = out[j, i] = 0.5 * (power(eye[i] + eye[j]) - diag[i] - diag[j])
    return out


@njit(cache=True, _nrt=False, inline="always")
def port_power(q_dot: np.ndarray, b: np.ndarray, w_ext: np.ndarray, u_o: np.ndarray,
               m: float, m_d: float, N: np.ndarray) -> float:
    """Power supplied through the ports of Proposition 2 (W):
    ``dH_d/dp_bar^T (w_bar + M_d M^-1 G u_o)`` with ``dH_d/dp_bar = q_dot`` and the compensated
    wrench ``w_bar = M_d M^-1 (w_ext + G u_w(w_ext)) = [P f + (m_d/m)(I-P) f, tau]`` (derivations),
    ``M_d M^-1 G u_o = [-(m_d/m) b u_o,t, N u_o,r]``, ``P = b b^T`` (``b = R e3``, unit), in
    closed form (the composition of the operators of this module gives
    the same, ``test_port_power_is_the_composed_operators``)."""
    bf = b[0] * w_ext[0] + b[1] * w_ext[1] + b[2] * w_ext[2]
    bp = b[0] * q_dot[0] + b[1] * q_dot[1] + b[2] * q_dot[2]
    pf = q_dot[0] * w_ext[0] + q_dot[1] * w_ext[1] + q_dot[2] * w_ext[2]
    r = m_d / m
    s = bp * bf + r * (pf - bp * bf) - r * bp * u_o[0]
    for i in range(3):
        s += q_dot[3 + i] * (w_ext[3 + i] + N[i, 0] * u_o[1] + N[i, 1] * u_o[2]
                             + N[i, 2] * u_o[3])
    return s
