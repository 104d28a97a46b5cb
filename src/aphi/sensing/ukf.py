"""Unscented Kalman filter on the manifold: IMU propagation, delayed motion-capture updates
(paper Sec. 4.1: 120 Hz motion capture + 1 kHz IMU -> 1 kHz state estimate).

State (16 numbers, ``X_*`` offsets): position ``p`` (world NED, m), velocity ``v`` (world,
m/s), attitude quaternion ``q`` (body -> world, ``[w, x, y, z]``), accelerometer bias ``b_a``
(body, m/s^2), gyro bias ``b_g`` (body, rad/s). Its uncertainty lives in the 15-dimensional
tangent space (``E_*`` offsets): ``x = x_hat [+] d`` with

    p = p_hat + d_p,  v = v_hat + d_v,  q = q_hat Exp(d_theta),  b = b_hat + d_b,

``d_theta`` a body rotation vector. Sigma points are retracted onto the manifold, propagated
and mapped back with ``[-]`` (``Log`` of the relative quaternion), so attitudes are never
averaged as Euler angles (UKF-M, Brossard, Bonnabel and Barrau 2020).

* **Propagation** over ``dt`` with the IMU sample ``[a_m, w_m]`` that ends the step: the IMU
  reports the mean specific force and rate over its sample period (an anti-aliased IMU, see
  :mod:`aphi.sim.loop`), so the step integrates the rate exactly to first order in its
  change; a point sample held over the step instead leaves ``omega_dot dt^2 / 2`` per step,
  several times the gyro noise while the robot is pushed. ``a = R (a_m - b_a) + g e3``,
  ``p += v dt + a dt^2 / 2``, ``v += a dt``, ``q = q Exp((w_m - b_g) dt)``, biases constant;
  the additive tangent-space process noise per step is
  ``Q = diag((a_std dt^2/2)^2, (a_std dt)^2, (g_std dt)^2, a_walk^2 dt, g_walk^2 dt)``.
* **Update** with a pose ``[p_m, q_m]``: innovation ``[p_m - p_hat, Log(q_hat^-1 q_m)]``,
  noise ``diag(pos_std^2, att_std^2)``.
* **Measurement delay**: the filter keeps a ring buffer of its posterior, covariance, the IMU
  sample and the pose captured at each of the last ``B`` steps. A pose captured at step
  ``j`` and arriving ``L`` steps later is fused at step ``j`` (where it was true) and the
  filter re-propagates through the stored IMU samples to the present ("filter
  recalculation"): the exact result of a filter that had the pose on time, at the cost of
  ``L`` extra propagations per capture.

The filter is hand-written rather than taken from filterpy: the compiled loop needs it in
numba (filterpy's UKF is pure Python with per-call allocation, ~1000x slower per step, and
can only be called between compiled chunks), and the manifold retraction, the delay
buffer and a failure flag instead of an exception are what it would need customizing for.
Numerical kernels on float64 arrays; nothing allocates per step (``ws`` is the scratch).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi.model.frames import (
    attitude_is_regular,
    euler_from_quat,
    euler_rate_matrix,
    quat_conj_mul,
    quat_exp,
    quat_log,
    quat_mul,
)

__all__ = [
    "UKF_NE", "UKF_NX", "UKF_WS_ROWS", "X_BA", "X_BG", "X_P", "X_Q", "X_V", "Estimate",
    "UkfBuffers", "UkfParams",
    "cholesky_lower", "estimate_to_state", "imu_propagate", "state_difference", "state_retract",
    "ukf_nees", "ukf_predict", "ukf_step", "ukf_update_pose", "ukf_weights",
]

X_P, X_V, X_Q, X_BA, X_BG = 0, 3, 6, 10, 13
UKF_NX = 16
UKF_NE = 15
N_SIGMA = 2 * UKF_NE + 1
MEAS_WIDTH = 8
"""Ring-buffer pose slot: ``[p_m (3), q_m (4), captured flag]``."""

# rows of the scratch array ws (UKF_WS_ROWS, UKF_NX)
_W_SIG = 0                 # 31 rows: tangent deviations of the sigma points
_W_L = _W_SIG + N_SIGMA    # 15 rows: Cholesky factor of P
_W_XF = _W_L + UKF_NE      # propagated mean
_W_XA = _W_XF + 1          # a sigma point
_W_XS = _W_XA + 1          # a propagated sigma point
_W_D = _W_XS + 1           # a tangent vector
_W_MEAN = _W_D + 1         # mean tangent deviation
_W_Z = _W_MEAN + 1         # 31 rows: measurement deviations
_W_PZZ = _W_Z + N_SIGMA    # 6 rows: innovation covariance
_W_LZ = _W_PZZ + 6         # 6 rows: its Cholesky factor
_W_PXZ = _W_LZ + 6         # 15 rows: cross covariance (then the gain)
_W_NU = _W_PXZ + UKF_NE    # innovation
_W_Q4 = _W_NU + 1          # quaternion scratch
UKF_WS_ROWS = _W_Q4 + 1


def ukf_weights(alpha: float, beta: float, kappa: float) -> np.ndarray:
    """``[sqrt(n + lambda), W_m0, W_c0, W_j]`` of the scaled unscented transform on the
    15-dimensional tangent space, ``lambda = alpha^2 (n + kappa) - n``."""
    n = UKF_NE
    lam = alpha * alpha * (n + kappa) - n
    if n + lam <= 0.0:
        raise ValueError(f"alpha^2 (n + kappa) must be > 0, got {n + lam}")
    wm0 = lam / (n + lam)
    return np.array([math.sqrt(n + lam), wm0, wm0 + 1.0 - alpha * alpha + beta,
                     0.5 / (n + lam)])


@njit(cache=True, _nrt=False)
def cholesky_lower(A: np.ndarray, n: int, L: np.ndarray) -> bool:
    """``A[:n, :n] = L L^T`` with ``L`` lower triangular; False unless ``A`` is positive
    definite (then ``L`` is unusable)."""
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True, _nrt=False)
def _cholesky_solve(L: np.ndarray, n: int, b: np.ndarray) -> None:
    """``b = (L L^T)^-1 b`` in place."""
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * b[k]
        b[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= L[k, i] * b[k]
        b[i] = s / L[i, i]


@njit(cache=True, _nrt=False, inline="always")
def state_retract(x: np.ndarray, d: np.ndarray, q4: np.ndarray, out: np.ndarray) -> None:
    """``out = x [+] d`` (``q4``: 4 floats of scratch)."""
    for j in range(6):
        out[j] = x[j] + d[j]
    quat_exp(d[6:9], q4)
    quat_mul(x[X_Q:X_Q + 4], q4, out[X_Q:X_Q + 4])
    for j in range(6):
        out[X_BA + j] = x[X_BA + j] + d[9 + j]


@njit(cache=True, _nrt=False, inline="always")
def state_difference(a: np.ndarray, b: np.ndarray, q4: np.ndarray, out: np.ndarray) -> None:
    """``out = a [-] b``, the tangent vector with ``b [+] out = a``."""
    for j in range(6):
        out[j] = a[j] - b[j]
    quat_conj_mul(b[X_Q:X_Q + 4], a[X_Q:X_Q + 4], q4)
    quat_log(q4, out[6:9])
    for j in range(6):
        out[9 + j] = a[X_BA + j] - b[X_BA + j]


@njit(cache=True, _nrt=False, inline="always")
def imu_propagate(x: np.ndarray, imu: np.ndarray, g: float, dt: float, q4: np.ndarray,
                  out: np.ndarray) -> None:
    """Strapdown step of ``x`` over ``dt`` (s) with the IMU sample ``imu = [a_m, w_m]``
    (body; m/s^2, rad/s) held: ``out = f(x, imu)`` (``q4``: 8 floats of scratch). The specific
    force is rotated with the mid-step attitude ``q Exp(omega dt / 2)``."""
    q = x[X_Q:X_Q + 4]
    for j in range(3):
        q4[4 + j] = 0.5 * (imu[3 + j] - x[X_BG + j]) * dt
    quat_exp(q4[4:7], q4[0:4])                      # half-step rotation
    quat_mul(q, q4[0:4], out[X_Q:X_Q + 4])          # mid-step attitude (for now in out)
    w, qx, qy, qz = out[X_Q], out[X_Q + 1], out[X_Q + 2], out[X_Q + 3]
    a0 = imu[0] - x[X_BA]
    a1 = imu[1] - x[X_BA + 1]
    a2 = imu[2] - x[X_BA + 2]
    # a_world = R(q_mid) a_body + g e3
    aw0 = (1 - 2 * (qy * qy + qz * qz)) * a0 + 2 * (qx * qy - w * qz) * a1 \
        + 2 * (qx * qz + w * qy) * a2
    aw1 = 2 * (qx * qy + w * qz) * a0 + (1 - 2 * (qx * qx + qz * qz)) * a1 \
        + 2 * (qy * qz - w * qx) * a2
    aw2 = 2 * (qx * qz - w * qy) * a0 + 2 * (qy * qz + w * qx) * a1 \
        + (1 - 2 * (qx * qx + qy * qy)) * a2 + g
    h = 0.5 * dt * dt
    out[0] = x[0] + x[3] * dt + aw0 * h
    out[1] = x[1] + x[4] * dt + aw1 * h
    out[2] = x[2] + x[5] * dt + aw2 * h
    out[3] = x[3] + aw0 * dt
    out[4] = x[4] + aw1 * dt
    out[5] = x[5] + aw2 * dt
    for j in range(4):                              # q Exp(w dt) = (q Exp(w dt / 2)) Exp(w dt / 2)
        q4[4 + j] = out[X_Q + j]
    quat_mul(q4[4:8], q4[0:4], out[X_Q:X_Q + 4])
    n = math.sqrt(out[6] * out[6] + out[7] * out[7] + out[8] * out[8] + out[9] * out[9])
    for j in range(4):
        out[X_Q + j] /= n
    for j in range(6):
        out[X_BA + j] = x[X_BA + j]


@njit(cache=True, _nrt=False, inline="always")
def _sigma(x: np.ndarray, L: np.ndarray, scale: float, j: int, d: np.ndarray,
           q4: np.ndarray, out: np.ndarray) -> None:
    """Sigma point ``j`` (1..30) of ``x``: ``x [+] (+-scale L[:, c])`` into ``out``; ``d`` gets
    the tangent offset."""
    c = (j - 1) % UKF_NE
    s = scale if j <= UKF_NE else -scale
    for r in range(UKF_NE):
        d[r] = s * L[r, c]
    state_retract(x, d, q4, out)


class UkfParams(NamedTuple):
    """The filter's assumptions (one vehicle; a batch has a leading vehicle axis)."""

    Q: np.ndarray   # (15,) process noise per step
    r: np.ndarray   # (6,) pose noise std
    w: np.ndarray   # (4,) unscented weights
    g: float        # gravity of the filter's model (m/s^2)
    dt: float       # IMU sample period = the control period (s)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> UkfParams:
        """The filter's assumptions from ``cfg.sensing`` (its noise scales over the IMU's and
        the motion capture's) at the control rate."""
        sens = cfg.sensing
        return UkfParams(ukf_process_noise(cfg),
                         sens.ukf.mocap_noise_scale
                         * np.repeat([sens.mocap.position_std_m, sens.mocap.attitude_std_rad], 3),
                         ukf_weights(sens.ukf.alpha, sens.ukf.beta, sens.ukf.kappa),
                         float(cfg.vehicle.g), 1.0 / cfg.rates.control_hz)


def ukf_process_noise(cfg: Any) -> np.ndarray:
    """Diagonal tangent-space process noise per control step (the filter's assumption: the
    IMU's noise and bias walks of ``cfg.sensing.imu`` scaled by ``ukf.imu_noise_scale``)."""
    imu = cfg.sensing.imu
    dt = 1.0 / cfg.rates.control_hz
    k = cfg.sensing.ukf.imu_noise_scale
    a, gy = k * imu.acc_noise_std_mps2, k * imu.gyro_noise_std_radps
    wa, wg = k * imu.acc_bias_walk_mps2_per_sqrt_s, k * imu.gyro_bias_walk_radps_per_sqrt_s
    return np.repeat([(0.5 * a * dt * dt) ** 2, (a * dt) ** 2, (gy * dt) ** 2, wa * wa * dt,
                      wg * wg * dt], 3)


class Estimate(NamedTuple):
    """A Gaussian estimate on the manifold: the filter's state and its error covariance."""

    x: np.ndarray  # (16,) [p, v, q, b_a, b_g]
    P: np.ndarray  # (15, 15) covariance of [p, v, theta (body), b_a, b_g]


class UkfBuffers(NamedTuple):
    """The filter's ring buffers over the last ``B`` steps (slot ``k % B``)."""

    x: np.ndarray     # (B, 16) posterior at each step
    P: np.ndarray     # (B, 15, 15) its covariance
    imu: np.ndarray   # (B, 6) the IMU sample taken at each step
    meas: np.ndarray  # (B, 8) the pose captured at each step [p, q, flag]


@njit(cache=True, _nrt=False)
def ukf_predict(uk: UkfParams, prior: Estimate, imu: np.ndarray, ws: np.ndarray,
                post: Estimate) -> bool:
    """Unscented propagation of ``prior`` over one IMU sample ``imu`` (6,) into ``post`` (must
    not alias it) with the filter ``uk`` (``uk.Q``: diagonal process noise (15); ``uk.w``:
    :func:`ukf_weights`). False when ``prior.P`` is not positive definite (nothing is written
    then)."""
    x, P, x_out, P_out = prior.x, prior.P, post.x, post.P
    g, dt, Q, w = uk.g, uk.dt, uk.Q, uk.w
    L = ws[_W_L:_W_L + UKF_NE]                    # (whole rows: C-contiguous views)
    if not cholesky_lower(P, UKF_NE, L):
        return False
    xf = ws[_W_XF]
    xa = ws[_W_XA]
    xs = ws[_W_XS]
    d = ws[_W_D, :UKF_NE]
    mean = ws[_W_MEAN, :UKF_NE]
    q4 = ws[_W_Q4, :8]
    sig = ws[_W_SIG:_W_SIG + N_SIGMA]
    imu_propagate(x, imu, g, dt, q4, xf)
    mean[:] = 0.0
    sig[0, :] = 0.0
    for j in range(1, N_SIGMA):
        _sigma(x, L, w[0], j, d, q4, xa)
        imu_propagate(xa, imu, g, dt, q4, xs)
        state_difference(xs, xf, q4, sig[j])
        for r in range(UKF_NE):
            mean[r] += w[3] * sig[j, r]
    _weighted_covariance(sig, UKF_NE, mean, w, P_out)
    for r in range(UKF_NE):
        P_out[r, r] += Q[r]
    state_retract(xf, mean, q4, x_out)
    return True


@njit(cache=True, _nrt=False)
def _weighted_covariance(sig: np.ndarray, n: int, mean: np.ndarray, w: np.ndarray,
                         out: np.ndarray) -> None:
    """``out[:n, :n] = W_c0 m m^T + sum_j W_j (s_j - m)(s_j - m)^T`` over the sigma deviations
    ``sig[1:, :n]`` (centred in place) with mean ``m``. ``sig`` and ``out`` are whole rows of
    C-contiguous arrays, so that the inner loop runs over unit-stride memory."""
    for r in range(n):
        for c in range(r + 1):
            out[r, c] = w[2] * mean[r] * mean[c]
    for j in range(1, sig.shape[0]):
        row = sig[j]
        for r in range(n):
            row[r] -= mean[r]
        for r in range(n):
            a = w[3] * row[r]
            orow = out[r]
            for c in range(r + 1):
                orow[c] += a * row[c]
    for r in range(n):
        for c in range(r):
            out[c, r] = out[r, c]


@njit(cache=True, _nrt=False)
def ukf_update_pose(x: np.ndarray, P: np.ndarray, z: np.ndarray, r_std: np.ndarray,
                    w: np.ndarray, ws: np.ndarray) -> float:
    """Fuse the pose ``z = [p_m (world, m), q_m]`` with noise std ``r_std = [pos (3, m), att
    (3, rad)]`` into ``(x, P)`` in place. Returns the normalized innovation squared (NIS,
    chi-square with 6 degrees of freedom when the filter is consistent), or -1 when a
    covariance is not positive definite (nothing is changed then)."""
    L = ws[_W_L:_W_L + UKF_NE]
    if not cholesky_lower(P, UKF_NE, L):
        return -1.0
    xa = ws[_W_XA]
    d = ws[_W_D, :UKF_NE]
    q4 = ws[_W_Q4, :8]
    sig = ws[_W_SIG:_W_SIG + N_SIGMA]
    zs = ws[_W_Z:_W_Z + N_SIGMA]
    zm = ws[_W_MEAN, :6]
    Pzz = ws[_W_PZZ:_W_PZZ + 6]
    Lz = ws[_W_LZ:_W_LZ + 6]
    Pxz = ws[_W_PXZ:_W_PXZ + UKF_NE, :6]
    nu = ws[_W_NU, :6]
    # predicted measurement of each sigma point, relative to that of the mean: h(X) [-] h(x)
    zm[:] = 0.0
    zs[0, :] = 0.0
    sig[0, :] = 0.0
    for j in range(1, N_SIGMA):
        _sigma(x, L, w[0], j, d, q4, xa)
        for r in range(UKF_NE):
            sig[j, r] = d[r]
        for r in range(3):
            zs[j, r] = xa[r] - x[r]
        state_difference(xa, x, q4, ws[_W_XS, :UKF_NE])
        for r in range(3):
            zs[j, 3 + r] = ws[_W_XS, 6 + r]
        for r in range(6):
            zm[r] += w[3] * zs[j, r]
    _weighted_covariance(zs, 6, zm, w, Pzz)            # centres zs[:, :6] in place
    for r in range(6):
        Pzz[r, r] += r_std[r] * r_std[r]
    for r in range(UKF_NE):
        for c in range(6):
            acc = 0.0
            for j in range(1, N_SIGMA):
                acc += w[3] * sig[j, r] * zs[j, c]
            Pxz[r, c] = acc
    if not cholesky_lower(Pzz, 6, Lz):
        return -1.0
    # innovation y [-] h(x) minus the mean deviation
    for r in range(3):
        nu[r] = z[r] - x[r] - zm[r]
    quat_conj_mul(x[X_Q:X_Q + 4], z[3:7], q4)
    quat_log(q4[0:4], q4[4:7])
    for r in range(3):
        nu[3 + r] = q4[4 + r] - zm[3 + r]
    # NIS = nu^T Pzz^-1 nu
    for r in range(6):
        q4[r] = nu[r]
    _cholesky_solve(Lz, 6, q4)
    nis = 0.0
    for r in range(6):
        nis += nu[r] * q4[r]
    # gain K = Pxz Pzz^-1 (row by row: K[r] = Pzz^-1 Pxz[r]), then d = K nu
    for r in range(UKF_NE):
        _cholesky_solve(Lz, 6, Pxz[r])
    for r in range(UKF_NE):
        acc = 0.0
        for c in range(6):
            acc += Pxz[r, c] * nu[c]
        d[r] = acc
    # P -= K Pzz K^T (Pzz is overwritten by the solves only through Lz; it is intact)
    for r in range(UKF_NE):
        for c in range(r + 1):
            acc = 0.0
            for a in range(6):
                ka = 0.0
                for b in range(6):
                    ka += Pzz[a, b] * Pxz[c, b]
                acc += Pxz[r, a] * ka
            v = 0.5 * (P[r, c] + P[c, r]) - acc
            P[r, c] = v
            P[c, r] = v
    state_retract(x, d, q4, xa)
    copy_into(x, xa)
    return nis


@njit(cache=True, _nrt=False)
def ukf_step(uk: UkfParams, buf: UkfBuffers, k: int, latency: int, imu: np.ndarray,
             ws: np.ndarray) -> float:
    """Advance the filter's ring buffers ``buf`` to step ``k`` with this step's IMU sample
    ``imu`` (6,) and fuse the pose captured ``latency`` steps ago, if any.

    ``buf.x (B, 16)``, ``buf.P (B, 15, 15)``: posterior and covariance at the last ``B`` steps
    (slot ``k % B``); ``buf.imu (B, 6)``: the IMU sample taken at each step; ``buf.meas (B,
    8)``: the pose captured at each step (``[p, q, flag]``, written by the caller before this
    call). Step 0 holds the initial estimate. Needs ``B >= latency + 2``. Returns the NIS of
    the fused pose, NaN when none was due, or -1 when a covariance lost positive definiteness.
    """
    bx, bP, bmeas = buf.x, buf.P, buf.meas
    B = bx.shape[0]
    copy_into(buf.imu[k % B], imu)
    if k > 0 and not _propagate_slot(uk, buf, k, ws):
        return -1.0
    j = k - latency
    if j < 0 or bmeas[j % B, 7] == 0.0:
        return math.nan
    s = j % B
    nis = ukf_update_pose(bx[s], bP[s], bmeas[s], uk.r, uk.w, ws)
    if nis < 0.0:
        return -1.0
    for m in range(j + 1, k + 1):
        if not _propagate_slot(uk, buf, m, ws):
            return -1.0
    return nis


@njit(cache=True, _nrt=False)
def _propagate_slot(uk: UkfParams, buf: UkfBuffers, m: int, ws: np.ndarray) -> bool:
    """Ring-buffer slot ``m`` from slot ``m - 1`` with the IMU sample of step ``m`` (the mean
    over the period between them)."""
    B = buf.x.shape[0]
    a, b = (m - 1) % B, m % B
    return ukf_predict(uk, Estimate(buf.x[a], buf.P[a]), buf.imu[b], ws,
                       Estimate(buf.x[b], buf.P[b]))


@njit(cache=True, _nrt=False)
def estimate_to_state(x: np.ndarray, gyro: np.ndarray, T: np.ndarray, q: np.ndarray,
                      q_dot: np.ndarray, omega: np.ndarray) -> bool:
    """The controller's state from the estimate: ``q = [p, eta]``, ``q_dot = [v, T(eta)
    omega]`` with ``omega = w_m - b_g`` (body, rad/s) from the latest gyro sample. False at the
    Euler singularity."""
    euler_from_quat(x[X_Q:X_Q + 4], q[3:6])
    if not attitude_is_regular(q[3:6]):
        return False
    euler_rate_matrix(q[3:6], T)
    for j in range(3):
        q[j] = x[X_P + j]
        q_dot[j] = x[X_V + j]
        omega[j] = gyro[j] - x[X_BG + j]
    for j in range(3):
        q_dot[3 + j] = T[j, 0] * omega[0] + T[j, 1] * omega[1] + T[j, 2] * omega[2]
    return True


@njit(cache=True, _nrt=False)
def ukf_nees(x_hat: np.ndarray, P: np.ndarray, x_true: np.ndarray, ws: np.ndarray) -> float:
    """Normalized estimation error squared ``e^T P^-1 e`` of ``e = x_true [-] x_hat``
    (chi-square with 15 degrees of freedom for a consistent filter); NaN if ``P`` is not
    positive definite."""
    L = ws[_W_L:_W_L + UKF_NE]
    if not cholesky_lower(P, UKF_NE, L):
        return math.nan
    e = ws[_W_D, :UKF_NE]
    y = ws[_W_MEAN, :UKF_NE]
    state_difference(x_true, x_hat, ws[_W_Q4, :8], e)
    copy_into(y, e)
    _cholesky_solve(L, UKF_NE, y)
    out = 0.0
    for r in range(UKF_NE):
        out += e[r] * y[r]
    return out
