"""Model of the onboard 6D F/T sensor (paper Sec. 3.2, 4.2).

The sensor sits between the body and the rigid tool. It reports, in its frame ``F_S`` and about
its origin ``P_S``, the wrench the tool exerts on the robot:

    w_S = [R^T f_t + f_m,  d_l x R^T f_t + R^T tau_t + r_c x f_m]      (body-aligned, eq. 71)
    f_m = m_t R^T (g e3 - a_c),   a_c = p_dd + R (w_dot x r + w x (w x r)),  r = d_s + r_c

(``m_t`` the tool mass, ``r_c`` its centre of mass from ``P_S``; the paper neglects the tool
mass, the default). Then ``w_meas = blkdiag(R_S^B^T) w_S + b + n`` with a bias ``b`` that
starts at the configured offset and drifts as a random walk, white noise ``n``, and
saturation at the measurement range (flagged).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._validation import as_attitude, as_vector, require_finite
from aphi.config.models import FtSensorConfig, ToolConfig
from aphi.model.frames import rotation_zyx
from aphi.sensing.ft_frames import body_aligned_to_sensor, tip_to_sensor
from aphi.sensing.noise import STREAM_FT, gaussian, seed_streams

__all__ = [
    "BodyMotion", "FtSensor", "FtSensorParams", "ft_sensor_imperfections",
    "ft_sensor_measure", "ft_sensor_record",
]


class FtSensorParams(NamedTuple):
    """The onboard F/T sensor and the tool geometry (one vehicle; a batch has a leading
    vehicle axis)."""

    enabled: int    # int: sampled in this run
    div: int        # int: physics steps per sample
    dt: float       # s, sample period
    noise: np.ndarray  # (6,)
    drift: np.ndarray  # (6,)
    range: np.ndarray  # (6,)
    tool_mass: float  # kg
    r_c: np.ndarray  # (3,) tool CoM from P_S, body-aligned
    R_SB: np.ndarray  # (3, 3)
    d_s: np.ndarray  # (3,)
    d_l: np.ndarray  # (3,) body-aligned

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> FtSensorParams:
        """The record of ``cfg.sensing.ft_sensor`` (off unless the scenario uses it)."""
        return ft_sensor_record(cfg.sensing.feeds("ft_sensor", scenario.sensing),
                                cfg.rates.physics_hz, cfg.sensing.ft_sensor, cfg.vehicle.tool)


def ft_sensor_record(enabled: bool, physics_hz: float, cfg: FtSensorConfig, tool: ToolConfig
                     ) -> FtSensorParams:
    """The record of a sensor (``cfg``) on ``tool``, sampled every ``physics_hz / rate_hz``
    physics steps where ``enabled``."""
    R_SB = np.ascontiguousarray(tool.R_sensor_to_body, dtype=float)
    return FtSensorParams(int(enabled), max(1, round(physics_hz / cfg.rate_hz)),
                          1.0 / cfg.rate_hz, np.asarray(cfg.noise_std, dtype=float),
                          np.asarray(cfg.drift_std_per_sqrt_s, dtype=float),
                          np.asarray(cfg.range, dtype=float), float(cfg.tool_mass_kg),
                          R_SB @ np.asarray(cfg.tool_com_sensor_m, dtype=float), R_SB,
                          np.asarray(tool.d_s_body_m, dtype=float), tool.d_l_body_m)


class BodyMotion(NamedTuple):
    """The vehicle's motion at a sample: what the tool's inertia loads the sensor with."""

    R: np.ndarray          # (3, 3) body to world
    p_dd: np.ndarray       # (3,) CoM acceleration, world (m/s^2)
    omega: np.ndarray      # (3,) body rate (rad/s)
    omega_dot: np.ndarray  # (3,) body angular acceleration (rad/s^2)


@njit(cache=True, _nrt=False)
def ft_sensor_measure(ft: FtSensorParams, motion: BodyMotion, g: float, w_tip: np.ndarray,
                      bias: np.ndarray, rng: np.ndarray, out: np.ndarray, tmp: np.ndarray
                      ) -> bool:
    """One sample ``out`` (6, sensor frame) of the sensor ``ft`` (:func:`ft_sensor_record`)
    on a vehicle in ``motion`` under gravity ``g``; returns True if it saturated.

    ``w_tip``: wrench applied at the tool tip (world frame). ``ft.r_c``: tool CoM from
    ``P_S``, body-aligned. ``bias`` (6) is the drifting offset, advanced by ``ft.dt`` (s) in
    place; ``rng`` the vehicle's noise streams. ``tmp``: scratch >= 6."""
    R, p_dd, omega, omega_dot = motion.R, motion.p_dd, motion.omega, motion.omega_dot
    d_s, d_l, r_c, tool_mass = ft.d_s, ft.d_l, ft.r_c, ft.tool_mass
    tip_to_sensor(R, d_l, w_tip, tmp)
    if tool_mass > 0.0:
        r0, r1, r2 = d_s[0] + r_c[0], d_s[1] + r_c[1], d_s[2] + r_c[2]
        wr0 = omega[1] * r2 - omega[2] * r1
        wr1 = omega[2] * r0 - omega[0] * r2
        wr2 = omega[0] * r1 - omega[1] * r0
        ab0 = omega_dot[1] * r2 - omega_dot[2] * r1 + omega[1] * wr2 - omega[2] * wr1
        ab1 = omega_dot[2] * r0 - omega_dot[0] * r2 + omega[2] * wr0 - omega[0] * wr2
        ab2 = omega_dot[0] * r1 - omega_dot[1] * r0 + omega[0] * wr1 - omega[1] * wr0
        fw0 = -tool_mass * (p_dd[0] + R[0, 0] * ab0 + R[0, 1] * ab1 + R[0, 2] * ab2)
        fw1 = -tool_mass * (p_dd[1] + R[1, 0] * ab0 + R[1, 1] * ab1 + R[1, 2] * ab2)
        fw2 = tool_mass * (g - p_dd[2] - (R[2, 0] * ab0 + R[2, 1] * ab1 + R[2, 2] * ab2))
        fb0 = R[0, 0] * fw0 + R[1, 0] * fw1 + R[2, 0] * fw2
        fb1 = R[0, 1] * fw0 + R[1, 1] * fw1 + R[2, 1] * fw2
        fb2 = R[0, 2] * fw0 + R[1, 2] * fw1 + R[2, 2] * fw2
        tmp[0] += fb0
        tmp[1] += fb1
        tmp[2] += fb2
        tmp[3] += r_c[1] * fb2 - r_c[2] * fb1
        tmp[4] += r_c[2] * fb0 - r_c[0] * fb2
        tmp[5] += r_c[0] * fb1 - r_c[1] * fb0
    body_aligned_to_sensor(ft.R_SB, tmp, out)
    return ft_sensor_imperfections(ft.noise, ft.drift, ft.range, ft.dt, bias, rng, out)


@njit(cache=True, _nrt=False)
def ft_sensor_imperfections(
    noise_std: np.ndarray, drift_std: np.ndarray, sat_range: np.ndarray, dt: float,
    bias: np.ndarray, rng: np.ndarray, w: np.ndarray,
) -> bool:
    """Turn an ideal reading ``w`` (6, sensor frame) into a real one in place: drifting bias
    (random walk, advanced by ``dt``), white noise, saturation at ``sat_range``. Returns True
    if it saturated."""
    sq = math.sqrt(dt)
    saturated = False
    for i in range(6):
        if drift_std[i] > 0.0:
            bias[i] += drift_std[i] * sq * gaussian(rng, STREAM_FT)
        v = w[i] + bias[i]
        if noise_std[i] > 0.0:
            v += noise_std[i] * gaussian(rng, STREAM_FT)
        if v > sat_range[i]:
            v = sat_range[i]
            saturated = True
        elif v < -sat_range[i]:
            v = -sat_range[i]
            saturated = True
        w[i] = v
    return saturated


class FtSensor:
    """Step-by-step F/T sensor (the same kernel as in the compiled loop).

    >>> s = FtSensor(cfg.sensing.ft_sensor, cfg.vehicle.tool, g=9.81, seed=0)  # doctest: +SKIP
    >>> w_meas, saturated = s.measure(eta, w_tip_world)                        # doctest: +SKIP

    Parameters
    ----------
    cfg : FtSensorConfig
        The sensor's imperfections (noise, drifting offset, range).
    tool : ToolConfig
        The sensor's mounting and the tool (its mass loads the sensor).
    g : float
        Gravity (m/s^2).
    seed : int
        Seed of the sensor's noise stream (the same seed gives the same readings).
    """

    def __init__(self, cfg: FtSensorConfig, tool: ToolConfig, g: float = 9.81,
                 seed: int = 0) -> None:
        self.cfg = cfg
        self.tool = tool
        if not (math.isfinite(g) and g > 0):
            raise ValueError(f"g must be > 0 (m/s^2), got {g}")
        self.g = float(g)
        self.dt = 1.0 / cfg.rate_hz
        self.bias = np.array(cfg.offset, dtype=float)
        self.rng = seed_streams(seed)
        self.record = ft_sensor_record(True, cfg.rate_hz, cfg, tool)
        """The compiled kernels' record of this sensor (:class:`FtSensorParams`)."""

    def measure(
        self,
        eta: np.ndarray,
        w_tip_world: np.ndarray,
        p_dd_world: np.ndarray | None = None,
        omega_body: np.ndarray | None = None,
        omega_dot_body: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool]:
        """One reading in ``F_S`` (N, N m) and the saturation flag.

        ``eta`` (rad, ZYX), ``w_tip_world`` the tool-tip wrench ``[f, tau]`` (world frame, N,
        N m); the optional CoM acceleration (world, m/s^2), body rate (rad/s) and body
        angular acceleration (rad/s^2) load the tool's mass. Every argument is checked
        (shape, finite numbers; ValueError naming it).

        Parameters
        ----------
        eta : ndarray
            The vehicle's attitude (3, rad, ZYX).
        w_tip_world : ndarray
            The wrench ``[f, tau]`` on the tool tip (6, world frame, N and N m).
        p_dd_world : ndarray or None
            The CoM acceleration (3, world, m/s^2); None: zero.
        omega_body : ndarray or None
            The body rate (3, rad/s); None: zero.
        omega_dot_body : ndarray or None
            The body angular acceleration (3, rad/s^2); None: zero.
        """
        R = np.empty((3, 3))
        rotation_zyx(as_attitude("eta", eta), R)
        z3 = np.zeros(3)
        w_tip = as_vector("w_tip_world", w_tip_world, 6)
        p_dd = z3 if p_dd_world is None else as_vector("p_dd_world", p_dd_world, 3)
        om = z3 if omega_body is None else as_vector("omega_body", omega_body, 3)
        om_d = z3 if omega_dot_body is None else as_vector("omega_dot_body", omega_dot_body, 3)
        out = np.empty(6)
        bias = self.bias.copy()
        sat = ft_sensor_measure(self.record, BodyMotion(R, p_dd, om, om_d), self.g, w_tip,
                                bias, self.rng, out, np.empty(6))
        require_finite("FtSensor.measure", out)
        self.bias = bias
        return out, bool(sat)
