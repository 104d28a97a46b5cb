"""IMU and motion-capture models (paper Sec. 4.1): the inputs of the state estimator.

* **IMU** at the control rate (the paper's 1 kHz): the accelerometer measures the specific
  force in the body frame, ``a_m = R^T (p_dd - g e3) + b_a + n_a`` (NED: at rest it reads
  ``-g`` along ``z_B``), the gyro ``w_m = omega + b_g + n_g``; the biases drift as random walks
  ``b(t + dt) = b(t) + sigma_walk sqrt(dt) n``. ``n_a``, ``n_g``: white, per sample. In the
  loop, ``p_dd`` and ``omega`` are their means over the sample period (the anti-aliasing
  of a real IMU's output filter), ``R`` the mid-period attitude.
* **Motion capture** at 120 Hz: position with white noise and attitude with a white body
  rotation-vector error (``q_m = q Exp(n_att)``), delivered after a latency (a pose of time
  ``t`` arrives at ``t + latency``) and lost during dropouts (each capture independently with
  ``dropout_probability``, or in scheduled windows).

The kernels draw from the ``STREAM_IMU`` and ``STREAM_MOCAP`` noise streams; the compiled loop
calls them for each vehicle (:mod:`aphi.sim.loop`), and the step-by-step classes below use the
same kernels and streams, so ``ImuModel(seed=s)`` reads exactly what a run with ``seed = s``
reads for the same motion.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._validation import as_finite, as_vector, require_finite
from aphi.model.frames import euler_from_quat, quat_exp, quat_from_euler, quat_mul, rotation_zyx
from aphi.sensing.noise import STREAM_IMU, STREAM_MOCAP, gaussian, seed_streams, uniform01

__all__ = [
    "Imu", "ImuModel", "Mocap", "MocapModel", "MocapSample", "imu_measure",
    "imu_record", "mocap_dropped", "mocap_measure", "mocap_record",
]


class Imu(NamedTuple):
    """The IMU: its noise, gravity and sample period (one vehicle; a batch has a leading
    vehicle axis)."""

    acc_std: float    # m/s^2, white noise per sample
    gyro_std: float   # rad/s
    acc_walk: float   # m/s^2 per sqrt(s), bias random walk
    gyro_walk: float  # rad/s per sqrt(s)
    g: float          # m/s^2, the gravity the accelerometer feels
    dt: float         # s, the sample period (the control period)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Imu:
        """The record of ``cfg.sensing.imu`` at the control rate."""
        return imu_record(cfg.sensing.imu, cfg.vehicle.g, 1.0 / cfg.rates.control_hz)


@njit(cache=True, _nrt=False)
def imu_measure(imu: Imu, R: np.ndarray, p_dd: np.ndarray, omega: np.ndarray, bias: np.ndarray,
                rng: np.ndarray, out: np.ndarray) -> None:
    """One sample ``out = [a_m (3, m/s^2, body), w_m (3, rad/s, body)]`` of the IMU ``imu``
    (:func:`imu_record`) on the motion ``R`` (body -> world), ``p_dd`` (world, m/s^2),
    ``omega`` (body, rad/s); ``bias`` (6) ``[b_a, b_g]`` is advanced by ``imu.dt`` (s) as a
    random walk in place first; ``rng``: the vehicle's noise streams."""
    g, dt, acc_std, gyro_std = imu.g, imu.dt, imu.acc_std, imu.gyro_std
    acc_walk, gyro_walk = imu.acc_walk, imu.gyro_walk
    sq = math.sqrt(dt)
    for i in range(3):
        bias[i] += acc_walk * sq * gaussian(rng, STREAM_IMU)
        bias[3 + i] += gyro_walk * sq * gaussian(rng, STREAM_IMU)
    f0, f1, f2 = p_dd[0], p_dd[1], p_dd[2] - g
    for i in range(3):
        spec = R[0, i] * f0 + R[1, i] * f1 + R[2, i] * f2
        out[i] = spec + bias[i] + acc_std * gaussian(rng, STREAM_IMU)
        out[3 + i] = omega[i] + bias[3 + i] + gyro_std * gaussian(rng, STREAM_IMU)


@njit(cache=True, _nrt=False)
def mocap_measure(p: np.ndarray, q: np.ndarray, position_std: float, attitude_std: float,
                  rng: np.ndarray, tmp: np.ndarray, out: np.ndarray) -> None:
    """One pose capture ``out[:7] = [p_m (3, m, world), q_m (4)]`` of the true position ``p``
    and attitude quaternion ``q``: ``p_m = p + n_p``, ``q_m = q Exp(n_att)`` (body rotation
    vector noise, rad). ``tmp``: 7 floats of scratch."""
    for j in range(3):
        out[j] = p[j] + position_std * gaussian(rng, STREAM_MOCAP)
        tmp[j] = attitude_std * gaussian(rng, STREAM_MOCAP)
    quat_exp(tmp[0:3], tmp[3:7])
    quat_mul(q, tmp[3:7], out[3:7])


@njit(cache=True, _nrt=False)
def mocap_dropped(t: float, windows: np.ndarray, n_windows: int, probability: float,
                  rng: np.ndarray) -> bool:
    """Whether the capture at ``t`` (s) is lost: inside a window ``[t0, t1)`` of
    ``windows[:n_windows]``, or with ``probability`` (a draw is made only when it is > 0)."""
    for j in range(n_windows):
        if windows[j, 0] <= t < windows[j, 1]:
            return True
    return probability > 0.0 and uniform01(rng, STREAM_MOCAP) < probability


class ImuModel:
    """Step-by-step IMU: ``measure(eta, p_dd_world, omega_body) -> (6,)``."""

    def __init__(self, rate_hz: float = 1000.0, g: float = 9.81, acc_std: float = 0.05,
                 gyro_std: float = 0.003, acc_bias: np.ndarray | None = None,
                 gyro_bias: np.ndarray | None = None, acc_walk: float = 1e-3,
                 gyro_walk: float = 1e-4, seed: int = 0) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        for name, v in (("acc_std", acc_std), ("gyro_std", gyro_std), ("acc_walk", acc_walk),
                        ("gyro_walk", gyro_walk)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v}")
        if not (math.isfinite(g) and g > 0):
            raise ValueError(f"g must be > 0 (m/s^2), got {g}")
        self.dt = 1.0 / rate_hz
        self.g = float(g)
        self.acc_std, self.gyro_std = float(acc_std), float(gyro_std)
        self.acc_walk, self.gyro_walk = float(acc_walk), float(gyro_walk)
        self.bias = np.r_[np.zeros(3) if acc_bias is None else as_vector("acc_bias", acc_bias, 3),
                          np.zeros(3) if gyro_bias is None else
                          as_vector("gyro_bias", gyro_bias, 3)]
        self.rng = seed_streams(seed)
        self.record = Imu(self.acc_std, self.gyro_std, self.acc_walk, self.gyro_walk, self.g,
                          self.dt)
        """The compiled kernel's record of this IMU (:class:`Imu`)."""

    def measure(self, eta: np.ndarray, p_dd_world: np.ndarray, omega_body: np.ndarray
                ) -> np.ndarray:
        """``[a_m (m/s^2), w_m (rad/s)]`` (6, body) for the attitude ``eta`` (rad, ZYX), the
        acceleration ``p_dd_world`` (m/s^2) and the rate ``omega_body`` (rad/s); every
        argument is checked (ValueError naming it)."""
        R = np.empty((3, 3))
        rotation_zyx(as_vector("eta", eta, 3), R)
        out = np.empty(6)
        bias = self.bias.copy()
        imu_measure(self.record, R, as_vector("p_dd_world", p_dd_world, 3),
                    as_vector("omega_body", omega_body, 3), bias, self.rng, out)
        require_finite("ImuModel.measure", out)
        self.bias = bias
        return out


@dataclass(frozen=True)
class MocapSample:
    t_measured: float
    """When the pose was true (s); it is delivered ``latency`` later."""
    position_world_m: np.ndarray
    quaternion: np.ndarray
    """Measured attitude ``[w, x, y, z]`` (body -> world)."""

    @property
    def eta_rad(self) -> np.ndarray:
        """The measured attitude as ZYX angles (rad)."""
        out = np.empty(3)
        euler_from_quat(self.quaternion, out)
        return out


class MocapModel:
    """Motion capture: ``sample(t, p, eta)`` at the capture rate; ``deliver(t)`` returns the
    samples whose latency has elapsed (dropped ones never arrive)."""

    def __init__(self, rate_hz: float = 120.0, position_std: float = 5e-4,
                 attitude_std: float = 2e-3, latency_s: float = 0.01,
                 dropout_probability: float = 0.0,
                 dropout_windows: list[tuple[float, float]] | None = None, seed: int = 0) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if not (math.isfinite(latency_s) and latency_s >= 0):
            raise ValueError(f"latency_s must be >= 0, got {latency_s}")
        if not 0.0 <= dropout_probability < 1.0:
            raise ValueError(f"dropout_probability must be in [0, 1), got {dropout_probability}")
        for name, v in (("position_std", position_std), ("attitude_std", attitude_std)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v}")
        for a, b in dropout_windows or []:
            if not (math.isfinite(a) and math.isfinite(b) and b > a):
                raise ValueError(f"dropout_windows: each window must be (t0, t1) with t1 > t0, "
                                 f"got ({a}, {b})")
        self.period = 1.0 / rate_hz
        self.position_std, self.attitude_std = float(position_std), float(attitude_std)
        self.latency = float(latency_s)
        self.p_drop = float(dropout_probability)
        self.windows = np.array(list(dropout_windows or []), dtype=float).reshape(-1, 2)
        self.rng = seed_streams(seed)
        self._queue: deque[MocapSample] = deque()
        self._next = 0.0
        self._tmp = np.empty(7)

    def sample(self, t: float, position_world_m: np.ndarray, eta_rad: np.ndarray) -> None:
        """Offer the true pose at ``t`` (s; position world m, ZYX angles rad); a capture is
        taken when one is due. Arguments are checked (ValueError naming them)."""
        t = as_finite("t", t)
        position_world_m = as_vector("position_world_m", position_world_m, 3)
        eta_rad = as_vector("eta_rad", eta_rad, 3)
        if t + 1e-12 < self._next:
            return
        self._next += self.period
        if mocap_dropped(t, self.windows, self.windows.shape[0], self.p_drop, self.rng):
            return
        q = np.empty(4)
        quat_from_euler(np.asarray(eta_rad, dtype=float), q)
        out = np.empty(7)
        mocap_measure(np.asarray(position_world_m, dtype=float), q, self.position_std,
                      self.attitude_std, self.rng, self._tmp, out)
        self._queue.append(MocapSample(t, out[:3].copy(), out[3:7].copy()))

    def deliver(self, t: float) -> list[MocapSample]:
        """Samples that arrive by time ``t`` (oldest first)."""
        t = as_finite("t", t)
        out = []
        while self._queue and self._queue[0].t_measured + self.latency <= t + 1e-12:
            out.append(self._queue.popleft())
        return out


class Mocap(NamedTuple):
    """Motion capture (one vehicle; a batch has a leading vehicle axis, windows padded)."""

    period: float   # s
    pos_std: float  # m
    att_std: float  # rad
    p_drop: float
    latency: int    # int: control steps
    windows: np.ndarray  # (W, 2) dropout windows [t0, t1) s
    n_windows: int  # int

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Mocap:
        """The record of ``cfg.sensing.mocap`` (its latency in control periods)."""
        return mocap_record(cfg.sensing.mocap, mocap_latency_steps(cfg))


def imu_record(cfg: Any, g: float, dt: float) -> Imu:
    """The record of an IMU (``cfg``: :class:`~aphi.config.models.ImuConfig`) sampled every
    ``dt`` (s) under gravity ``g`` (m/s^2)."""
    return Imu(float(cfg.acc_noise_std_mps2), float(cfg.gyro_noise_std_radps),
               float(cfg.acc_bias_walk_mps2_per_sqrt_s), float(cfg.gyro_bias_walk_radps_per_sqrt_s),
               float(g), float(dt))


def mocap_latency_steps(cfg: Any) -> int:
    """The motion-capture latency of ``cfg.sensing.mocap`` in whole control periods."""
    return round(cfg.sensing.mocap.latency_s * cfg.rates.control_hz)


def mocap_record(cfg: Any, latency_steps: int) -> Mocap:
    return Mocap(1.0 / cfg.rate_hz, float(cfg.position_std_m), float(cfg.attitude_std_rad),
                 float(cfg.dropout_probability), int(latency_steps),
                 np.array(cfg.dropout_windows_s, dtype=float).reshape(-1, 2),
                 len(cfg.dropout_windows_s))


