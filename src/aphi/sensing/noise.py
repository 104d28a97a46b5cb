"""Seedable noise for the compiled loop: a counter-based splitmix64 stream per vehicle and
per signal group, so a run's noise does not depend on the batch it runs in, nor on which
other components draw numbers.

Streams (rows of the ``(n, N_STREAMS)`` uint64 state): ``STREAM_STATE`` (state noise, eq. 34),
``STREAM_WRENCH`` (wrench-measurement noise, eq. 51), ``STREAM_FT`` (F/T white noise and drift),
``STREAM_IMU`` (IMU noise and bias walk), ``STREAM_MOCAP`` (motion-capture noise, dropouts),
``STREAM_TELEMETRY`` (rotor-speed telemetry noise).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "N_STREAMS", "STREAM_FT", "STREAM_IMU", "STREAM_MOCAP", "STREAM_STATE", "STREAM_TELEMETRY",
    "STREAM_WRENCH", "Noise", "add_noise", "gaussian", "noise_record",
    "seed_streams", "uniform01",
]

STREAM_STATE, STREAM_WRENCH, STREAM_FT, STREAM_IMU, STREAM_MOCAP = 0, 1, 2, 3, 4
STREAM_TELEMETRY = 5
N_STREAMS = 6
GAUSSIAN, UNIFORM = 0, 1

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True, _nrt=False)
def _mix(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, _nrt=False)
def uniform01(state: np.ndarray, j: int) -> float:
    """Next uniform number in [0, 1) of stream ``state[j]`` (advances it)."""
    state[j] += _GOLDEN
    z = _mix(state[j])
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, _nrt=False)
def gaussian(state: np.ndarray, j: int) -> float:
    """Standard normal number (Box-Muller) from stream ``state[j]``."""
    u1 = uniform01(state, j)
    u2 = uniform01(state, j)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, _nrt=False)
def add_noise(state: np.ndarray, j: int, kind: int, level: np.ndarray, x: np.ndarray) -> None:
    """``x += noise`` per entry: Gaussian with std ``level`` or uniform in ``[-level, level]``.
    Entries with a zero level draw nothing (the stream is not advanced for them)."""
    for i in range(x.shape[0]):
        if level[i] == 0.0:
            continue
        if kind == GAUSSIAN:
            x[i] += level[i] * gaussian(state, j)
        else:
            x[i] += level[i] * (2.0 * uniform01(state, j) - 1.0)


@njit(cache=True, _nrt=False)
def _mix_into(z: np.ndarray, out: np.ndarray) -> None:
    for j in range(z.shape[0]):
        out[j] = _mix(z[j])


def seed_streams(seed: int) -> np.ndarray:
    """Independent stream states for one vehicle from a user seed.

    Each start state is the splitmix64 output of ``(seed, stream)``: a stream advances its
    state by a constant, so start states that differ by a multiple of that constant (as
    ``seed * constant`` would) give the same numbers shifted; hashed start points are spread
    over the 2^64 cycle, so two seeds' sequences do not overlap in any practical run.

    Distinct seeds give distinct streams: the seed is bounded to [0, 2^64 - 1] (larger
    values are refused, since they would wrap onto a smaller seed), the multiplier is odd, so
    ``seed -> seed * C + c_j mod 2^64`` is one-to-one, and splitmix64's finaliser is a
    bijection of 64-bit words."""
    seed = int(seed)
    if not 0 <= seed < 1 << 64:
        raise ValueError(f"seed must be an integer in [0, 2^64 - 1], got {seed}")
    z = np.array([(int(seed) * 0xD1B54A32D192ED03 + (j + 1) * 0x8CB92BA72F3D8DD7) % (1 << 64)
                  for j in range(N_STREAMS)], dtype=np.uint64)
    out = np.empty(N_STREAMS, dtype=np.uint64)
    _mix_into(z, out)
    return out


class Noise(NamedTuple):
    """Measurement noise (34), (51) of the state and the wrench (one vehicle; a batch has a
    leading vehicle axis)."""

    kind: int       # int: GAUSSIAN or UNIFORM
    state: np.ndarray  # (12,) [position, attitude, velocity, Euler rate] levels
    wrench: np.ndarray  # (6,) levels of the true wrench source
    att_bias: np.ndarray  # (3,) constant attitude-estimate error (rad)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Noise:
        """The record of ``cfg.sensing.noise``."""
        return noise_record(cfg.sensing.noise)


def noise_record(cfg: Any) -> Noise:
    """The record of a :class:`~aphi.config.models.NoiseConfig`."""
    return Noise(GAUSSIAN if cfg.kind == "gaussian" else UNIFORM,
                 np.r_[cfg.position_m, cfg.attitude_rad, cfg.velocity_mps, cfg.euler_rate_radps],
                 np.asarray(cfg.wrench, dtype=float), np.asarray(cfg.attitude_bias_rad,
                                                                  dtype=float))

