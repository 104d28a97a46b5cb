"""Frames and attitude kinematics (derivations, "Conventions"; paper Sec. 2.2).

* World frame NED, gravity ``+g e3``.
* ``eta = [phi, theta, psi]`` roll-pitch-yaw, ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body
  components to world components.
* ``eta_dot = T(eta) omega`` with ``omega`` the body angular velocity, paper eq. (7).
* Unit quaternions ``q = [w, x, y, z]`` (Hamilton, scalar first) for the state estimator: the
  same body -> world rotation, ``R(q) = R(eta)``; ``Exp``/``Log`` map body rotation vectors
  (``q Exp(d)`` perturbs ``q`` by ``d`` about body axes).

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
    "euler_from_quat",
    "euler_rate_matrix",
    "euler_rate_matrix_dot",
    "euler_rate_matrix_inv",
    "euler_trig",
    "hat",
    "matvec3",
    "quat_conj_mul",
    "quat_exp",
    "quat_from_euler",
    "quat_log",
    "quat_mul",
    "quat_rotation",
    "quats_from_euler",
    "rotation_from_trig",
    "rotation_zyx",
    "rotations_zyx",
]

COS_THETA_MIN = 1e-3
"""Attitudes with ``|cos(theta)| < COS_THETA_MIN`` (within 0.06 deg of +-pi/2) are refused."""


class SingularAttitudeError(ValueError):
    """The attitude is at (or too near) the Euler singularity ``theta = +-pi/2``."""


@njit(cache=True, _nrt=False)
def attitude_is_regular(eta: np.ndarray) -> bool:
    """True when ``|cos(theta)| >= COS_THETA_MIN`` and the angles are finite."""
    c = math.cos(eta[1])
    return math.isfinite(eta[0]) and math.isfinite(eta[2]) and abs(c) >= COS_THETA_MIN


def check_attitude(eta: np.ndarray, name: str = "eta") -> None:
    """Raise :class:`SingularAttitudeError` near ``theta = +-pi/2`` (Python-side guard).

    Parameters
    ----------
    eta : ndarray
        ZYX Euler angles ``[phi, theta, psi]`` (rad).
    name : str
        What the message calls them.
    """
    if not attitude_is_regular(np.asarray(eta, dtype=np.float64)):
        raise SingularAttitudeError(
            f"{name}: theta = {float(eta[1]):.6g} rad is within the Euler singularity guard "
            f"(|cos theta| < {COS_THETA_MIN}) or not finite; T(eta) is not invertible there"
        )


@njit(cache=True, _nrt=False)
def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a x b`` (3-vectors; ``out`` must not alias ``a`` or ``b``)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, _nrt=False)
def matvec3(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out = A x`` for a 3x3 ``A`` (explicit loop: no BLAS call, no allocation)."""
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@njit(cache=True, _nrt=False)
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


@njit(cache=True, _nrt=False, inline="always")
def euler_trig(eta: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """``(cos phi, sin phi, cos theta, sin theta, cos psi, sin psi)`` of ``eta``: computed once
    by a step that needs ``R(eta)`` and ``T(eta)`` of one attitude (the physics derivative:
    the sines and cosines were a quarter of the loop's time when each of its parts took its
    own)."""
    return (math.cos(eta[0]), math.sin(eta[0]), math.cos(eta[1]), math.sin(eta[1]),
            math.cos(eta[2]), math.sin(eta[2]))


@njit(cache=True, _nrt=False, inline="always")
def rotation_zyx(eta: np.ndarray, out: np.ndarray) -> None:
    """``R(eta) = Rz(psi) Ry(theta) Rx(phi)``: body -> world (NED)."""
    rotation_from_trig(euler_trig(eta), out)


@njit(cache=True, _nrt=False, inline="always")
def rotation_from_trig(trig: tuple[float, float, float, float, float, float],
                       out: np.ndarray) -> None:
    """:func:`rotation_zyx` from the attitude's :func:`euler_trig`."""
    cf, sf, ct, st, cp, sp = trig
    out[0, 0] = cp * ct
    out[0, 1] = cp * st * sf - sp * cf
    out[0, 2] = cp * st * cf + sp * sf
    out[1, 0] = sp * ct
    out[1, 1] = sp * st * sf + cp * cf
    out[1, 2] = sp * st * cf - cp * sf
    out[2, 0] = -st
    out[2, 1] = ct * sf
    out[2, 2] = ct * cf


@njit(cache=True, _nrt=False)
def _rotations_into(eta: np.ndarray, out: np.ndarray) -> None:
    for k in range(eta.shape[0]):
        rotation_zyx(eta[k], out[k])


def rotations_zyx(eta: np.ndarray) -> np.ndarray:
    """``R(eta_k)`` (body -> world) of each row of ``eta`` (n, 3): (n, 3, 3), for logs."""
    eta = np.ascontiguousarray(eta, dtype=np.float64)
    out = np.empty((eta.shape[0], 3, 3))
    _rotations_into(eta, out)
    return out


@njit(cache=True, _nrt=False)
def euler_rate_matrix(eta: np.ndarray, out: np.ndarray) -> None:
    """``T(eta)`` of ``eta_dot = T omega`` (conventions). Singular at cos(theta) = 0."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, tt = math.cos(eta[1]), math.tan(eta[1])
    out[0, 0], out[0, 1], out[0, 2] = 1.0, sf * tt, cf * tt
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cf, -sf
    out[2, 0], out[2, 1], out[2, 2] = 0.0, sf / ct, cf / ct


@njit(cache=True, _nrt=False)
def euler_rate_matrix_inv(eta: np.ndarray, out: np.ndarray) -> None:
    """``T(eta)^-1``: ``omega = T^-1 eta_dot`` (regular everywhere, but T is not)."""
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, -st
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cf, sf * ct
    out[2, 0], out[2, 1], out[2, 2] = 0.0, -sf, cf * ct


@njit(cache=True, _nrt=False)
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


@njit(cache=True, _nrt=False)
def quat_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """Hamilton product ``out = a b`` (``out`` must not alias ``a`` or ``b``)."""
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]


@njit(cache=True, _nrt=False)
def quat_conj_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = a^-1 b`` for unit quaternions (the rotation from ``a`` to ``b`` in ``a``'s
    body frame); ``out`` must not alias ``a`` or ``b``."""
    aw, ax, ay, az = a[0], -a[1], -a[2], -a[3]
    out[0] = aw * b[0] - ax * b[1] - ay * b[2] - az * b[3]
    out[1] = aw * b[1] + ax * b[0] + ay * b[3] - az * b[2]
    out[2] = aw * b[2] - ax * b[3] + ay * b[0] + az * b[1]
    out[3] = aw * b[3] + ax * b[2] - ay * b[1] + az * b[0]


@njit(cache=True, _nrt=False)
def quat_exp(d: np.ndarray, out: np.ndarray) -> None:
    """``Exp(d)``: the unit quaternion of the rotation vector ``d`` (rad). Below 0.01 rad
    (every IMU step) the half-angle sine and cosine are their series in ``|d|^2``, exact to
    double precision there and free of transcendental calls."""
    t2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    if t2 < 1e-4:
        h2 = 0.25 * t2                          # (|d| / 2)^2
        c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0 - h2 / 720.0))
        k = 0.5 * (1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0 - h2 / 5040.0)))
    else:
        th = math.sqrt(t2)
        c = math.cos(0.5 * th)
        k = math.sin(0.5 * th) / th
    out[0] = c
    out[1] = k * d[0]
    out[2] = k * d[1]
    out[3] = k * d[2]


@njit(cache=True, _nrt=False)
def quat_log(q: np.ndarray, out: np.ndarray) -> None:
    """``Log(q)``: rotation vector (rad, norm <= pi) of the unit quaternion ``q`` (either
    sign of ``q``); below 0.02 rad a series of ``atan`` (double precision there)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s2 = x * x + y * y + z * z
    if s2 < 1e-4 * w * w:
        # th / sin(th/2) = 2 atan(s / w) / s, series in r = (s / w)^2
        r = s2 / (w * w)
        k = 2.0 / w * (1.0 - r * (1.0 / 3.0 - r * (0.2 - r * (1.0 / 7.0 - r / 9.0))))
    else:
        s = math.sqrt(s2)
        k = 2.0 * math.atan2(s, w) / s
    out[0] = k * x
    out[1] = k * y
    out[2] = k * z


@njit(cache=True, _nrt=False)
def quat_rotation(q: np.ndarray, out: np.ndarray) -> None:
    """Rotation matrix (body -> world) of the unit quaternion ``q``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True, _nrt=False)
def quat_from_euler(eta: np.ndarray, out: np.ndarray) -> None:
    """``q = qz(psi) qy(theta) qx(phi)``: the quaternion of ``R(eta)``."""
    cf, sf = math.cos(0.5 * eta[0]), math.sin(0.5 * eta[0])
    ct, st = math.cos(0.5 * eta[1]), math.sin(0.5 * eta[1])
    cp, sp = math.cos(0.5 * eta[2]), math.sin(0.5 * eta[2])
    out[0] = cp * ct * cf + sp * st * sf
    out[1] = cp * ct * sf - sp * st * cf
    out[2] = cp * st * cf + sp * ct * sf
    out[3] = sp * ct * cf - cp * st * sf


@njit(cache=True, _nrt=False)
def _quats_into(eta: np.ndarray, out: np.ndarray) -> None:
    for k in range(eta.shape[0]):
        quat_from_euler(eta[k], out[k])


def quats_from_euler(eta: np.ndarray) -> np.ndarray:
    """:func:`quat_from_euler` (``[w, x, y, z]``) of each row of ``eta`` (n, 3): (n, 4)."""
    eta = np.ascontiguousarray(eta, dtype=np.float64)
    out = np.empty((eta.shape[0], 4))
    _quats_into(eta, out)
    return out


@njit(cache=True, _nrt=False)
def euler_from_quat(q: np.ndarray, out: np.ndarray) -> None:
    """ZYX angles ``[phi, theta, psi]`` (rad) of the unit quaternion ``q``
    (``theta`` in ``[-pi/2, pi/2]``)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0] = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    out[1] = math.asin(min(1.0, max(-1.0, s)))
    out[2] = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
