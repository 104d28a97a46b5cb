"""Frames and attitude kinematics (notes, "Conventions"; paper Sec. 2.2).

* World frame NED, gravity ``+g e3``.
* ``eta = [phi, theta, psi]`` roll-pitch-yaw, ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body
  components to world components.
* ``eta_dot = T(eta) omega`` with ``omega`` the body angular velocity, paper eq. (7).

Kernels are numba-compiled functions on float64 arrays that write into ``out`` (no
allocation), so the compiled stepping loop can call them without per-step garbage. ``T`` is
singular at ``theta = +-pi/2``: :func:`attitude_is_regular` is the guard every caller uses.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "COS_THETA_MIN",
    "SingularAttitudeError",
    "attitude_is_regular",
    "check_attitude",
    "cross",
    "euler_rate_matrix",
    "euler_rate_matrix_dot",
    "euler_rate_matrix_inv",
    "hat",
    "matvec3",
    "rotation_x",
    "rotation_z",
    "rotation_zyx",
]

COS_THETA_MIN = 1e-3
"""Attitudes with ``|cos(theta)| < COS_THETA_MIN`` (within 0.06 deg of +-pi/2) are refused."""


class SingularAttitudeError(ValueError):
    """The attitude is at (or too near) the Euler singularity ``theta = +-pi/2``."""


@njit(cache=True)
def attitude_is_regular(eta: np.ndarray) -> bool:
    """True when ``|cos(theta)| >= COS_THETA_MIN`` and the angles are finite."""
    c = math.cos(eta[1])
    return math.isfinite(eta[0]) and math.isfinite(eta[2]) and abs(c) >= COS_THETA_MIN


def check_attitude(eta: np.ndarray, name: str = "eta") -> None:
    """Raise :class:`SingularAttitudeError` near ``theta = +-pi/2`` (Python-side guard)."""
    if not attitude_is_regular(np.asarray(eta, dtype=np.float64)):
        raise SingularAttitudeError(
            f"{name}: theta = {float(eta[1]):.6g} rad is within the Euler singularity guard "
            f"(|cos theta| < {COS_THETA_MIN}) or not finite; T(eta) is not invertible there"
        )


@njit(cache=True)
def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a x b`` (3-vectors; ``out`` must not alias ``a`` or ``b``)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def matvec3(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out = A x`` for a 3x3 ``A`` (explicit loop: no BLAS call, no allocation)."""
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@njit(cache=True)
def hat(a: np.ndarray, out: np.ndarray) -> None:
    """Skew-symmetric matrix with ``hat(a) b = a x b``."""
    out[0, 0] = 0.0
    out[0, 1] = -a[2]
    out[0, 2] = a[1]
    out[1, 0] = a[2]
    out[1, 1] = 0.0
    out[1, 2] = -a[0]
    out[2, 0] = -a[1]
    out[2, 1] = a[0]
    out[2, 2] = 0.0


@njit(cache=True)
def rotation_x(angle: float, out: np.ndarray) -> None:
    """Elementary rotation about x."""
    c, s = math.cos(angle), math.sin(angle)
    out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, 0.0
    out[1, 0], out[1, 1], out[1, 2] = 0.0, c, -s
    out[2, 0], out[2, 1], out[2, 2] = 0.0, s, c


@njit(cache=True)
def rotation_z(angle: float, out: np.ndarray) -> None:
    """Elementary rotation about z."""
    c, s = math.cos(angle), math.sin(angle)
    out[0, 0], out[0, 1], out[0, 2] = c, -s, 0.0
    out[1, 0], out[1, 1], out[1, 2] = s, c, 0.0
    out[2, 0], out[2, 1], out[2, 2] = 0.0, 0.0, 1.0


@njit(cache=True)
def rotation_zyx(eta: np.ndarray, out: np.ndarray) -> None:
    """``R(eta) = Rz(psi) Ry(theta) Rx(phi)``: body -> world (NED)."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    cp, sp = math.cos(eta[2]), math.sin(eta[2])
    out[0, 0] = cp * ct
    out[0, 1] = cp * st * sf - sp * cf
    out[0, 2] = cp * st * cf + sp * sf
    out[1, 0] = sp * ct
    out[1, 1] = sp * st * sf + cp * cf
    out[1, 2] = sp * st * cf - cp * sf
    out[2, 0] = -st
    out[2, 1] = ct * sf
    out[2, 2] = ct * cf


@njit(cache=True)
def euler_rate_matrix(eta: np.ndarray, out: np.ndarray) -> None:
    """``T(eta)`` of ``eta_dot = T omega`` (notes, Conventions). Singular at cos(theta) = 0."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, tt = math.cos(eta[1]), math.tan(eta[1])
    out[0, 0], out[0, 1], out[0, 2] = 1.0, sf * tt, cf * tt
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cf, -sf
    out[2, 0], out[2, 1], out[2, 2] = 0.0, sf / ct, cf / ct


@njit(cache=True)
def euler_rate_matrix_inv(eta: np.ndarray, out: np.ndarray) -> None:
    """``T(eta)^-1``: ``omega = T^-1 eta_dot`` (regular everywhere, but T is not)."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, -st
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cf, sf * ct
    out[2, 0], out[2, 1], out[2, 2] = 0.0, -sf, cf * ct


@njit(cache=True)
def euler_rate_matrix_dot(eta: np.ndarray, eta_dot: np.ndarray, out: np.ndarray) -> None:
    """``d/dt T(eta)`` along ``eta_dot``, analytic."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    tt = st / ct
    sec2 = 1.0 / (ct * ct)
    fd, td = eta_dot[0], eta_dot[1]
    out[0, 0] = 0.0
    out[0, 1] = cf * fd * tt + sf * td * sec2
    out[0, 2] = -sf * fd * tt + cf * td * sec2
    out[1, 0] = 0.0
    out[1, 1] = -sf * fd
    out[1, 2] = -cf * fd
    out[2, 0] = 0.0
    out[2, 1] = cf * fd / ct + sf * st * td * sec2
    out[2, 2] = -sf * fd / ct + cf * st * td * sec2
