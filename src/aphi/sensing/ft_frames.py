"""F/T sensor frame transforms, paper eqs. (69)-(72) as corrected in the notes.

Frames: ``F_S`` the sensor frame, ``F_Sb`` at the sensor origin ``P_S`` with body-aligned axes,
``F_B`` the body frame at the CoM, ``F_W`` the world frame. Wrenches are ``[f, tau]``.

* (69)-(70): ``w_s = blkdiag(R_S^B, R_S^B) w_meas`` (sensor -> body-aligned components),
* (71): ``f_s = R^T f_t``, ``tau_s = d_l x f_s + R^T tau_t`` (tip wrench in the world -> at
  ``P_S``, body-aligned), with ``d_l = R_S^B bar d_l`` (``P_S`` -> tip),
* (72, corrected): ``f_ext = R f_s``, ``tau_ext = tau_s + d_s x f_s`` (at the CoM: force in the
  world frame, torque in the body frame), ``d_s`` the CoM -> ``P_S`` offset in the body frame.
  The printed (72) mixes frames.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "body_aligned_to_sensor",
    "sensor_to_body_aligned",
    "sensor_to_com",
    "sensor_to_tip",
    "tip_to_sensor",
]


@njit(cache=True, _nrt=False)
def sensor_to_body_aligned(R_SB: np.ndarray, w_meas: np.ndarray, out: np.ndarray) -> None:
    """(70): ``out = blkdiag(R_S^B, R_S^B) w_meas`` (``F_S`` -> ``F_Sb``)."""
    for i in range(3):
        out[i] = R_SB[i, 0] * w_meas[0] + R_SB[i, 1] * w_meas[1] + R_SB[i, 2] * w_meas[2]
        out[3 + i] = R_SB[i, 0] * w_meas[3] + R_SB[i, 1] * w_meas[4] + R_SB[i, 2] * w_meas[5]


@njit(cache=True, _nrt=False)
def body_aligned_to_sensor(R_SB: np.ndarray, w_s: np.ndarray, out: np.ndarray) -> None:
    """Inverse of (70): ``out = blkdiag(R_S^B^T, R_S^B^T) w_s`` (``F_Sb`` -> ``F_S``)."""
    for i in range(3):
        out[i] = R_SB[0, i] * w_s[0] + R_SB[1, i] * w_s[1] + R_SB[2, i] * w_s[2]
        out[3 + i] = R_SB[0, i] * w_s[3] + R_SB[1, i] * w_s[4] + R_SB[2, i] * w_s[5]


@njit(cache=True, _nrt=False)
def tip_to_sensor(R: np.ndarray, d_l: np.ndarray, w_tip: np.ndarray, out: np.ndarray) -> None:
    """(71): the tip wrench ``[f_t, tau_t]`` (world frame, at ``P_T``) seen at ``P_S``
    (``F_Sb``): ``f_s = R^T f_t``, ``tau_s = d_l x f_s + R^T tau_t``."""
    for i in range(3):
        out[i] = R[0, i] * w_tip[0] + R[1, i] * w_tip[1] + R[2, i] * w_tip[2]
    t0 = R[0, 0] * w_tip[3] + R[1, 0] * w_tip[4] + R[2, 0] * w_tip[5]
    t1 = R[0, 1] * w_tip[3] + R[1, 1] * w_tip[4] + R[2, 1] * w_tip[5]
    t2 = R[0, 2] * w_tip[3] + R[1, 2] * w_tip[4] + R[2, 2] * w_tip[5]
    out[3] = d_l[1] * out[2] - d_l[2] * out[1] + t0
    out[4] = d_l[2] * out[0] - d_l[0] * out[2] + t1
    out[5] = d_l[0] * out[1] - d_l[1] * out[0] + t2


@njit(cache=True, _nrt=False)
def sensor_to_tip(R: np.ndarray, d_l: np.ndarray, w_s: np.ndarray, out: np.ndarray) -> None:
    """Inverse of (71): ``f_t = R f_s``, ``tau_t = R (tau_s - d_l x f_s)`` (world, at ``P_T``)."""
    a0 = w_s[3] - (d_l[1] * w_s[2] - d_l[2] * w_s[1])
    a1 = w_s[4] - (d_l[2] * w_s[0] - d_l[0] * w_s[2])
    a2 = w_s[5] - (d_l[0] * w_s[1] - d_l[1] * w_s[0])
    for i in range(3):
        out[i] = R[i, 0] * w_s[0] + R[i, 1] * w_s[1] + R[i, 2] * w_s[2]
        out[3 + i] = R[i, 0] * a0 + R[i, 1] * a1 + R[i, 2] * a2


@njit(cache=True, _nrt=False)
def sensor_to_com(R: np.ndarray, d_s: np.ndarray, w_s: np.ndarray, out: np.ndarray) -> None:
    """(72, corrected): ``f_ext = R f_s`` (world), ``tau_ext = tau_s + d_s x f_s`` (body)."""
    for i in range(3):
        out[i] = R[i, 0] * w_s[0] + R[i, 1] * w_s[1] + R[i, 2] * w_s[2]
    out[3] = w_s[3] + d_s[1] * w_s[2] - d_s[2] * w_s[1]
    out[4] = w_s[4] + d_s[2] * w_s[0] - d_s[0] * w_s[2]
    out[5] = w_s[5] + d_s[0] * w_s[1] - d_s[1] * w_s[0]
