"""High-level position tracker, paper Sec. 4.3, eqs. (73)-(76) as corrected in the notes.

From (28) a thrust input ``u_o,t`` accelerates the target by ``-(1/m) R e3 u_o,t`` (mass ``m``,
not ``m_d``). With the desired acceleration (NED)

    a_d = p_dd_d + K_d (p_dot_d - p_dot) + K_p,pos (p_d - p)

the tracker commands

    u_o,t = (m (g - a_d,z) + f_press) / (c_phi c_theta)                     (73, corrected)
    [s_theta, s_phi]_c = -(m / u_o,t) W(phi, psi)^-1 [a_d,x, a_d,y]         (74)-(75)
    W = [[c_phi c_psi, s_psi], [c_phi s_psi, -c_psi]]
    s_c = (2 s_max / pi) atan(pi s / (2 s_max)),  s_max = sin(r_l)           (slope-1 soft sat.)
    theta* = asin(s_theta,c),  phi* = asin(s_phi,c),  psi* = given           (76, corrected)

and ``u_o = [u_o,t, 0, 0, 0]``; ``f_press`` (0 in free flight) is an upward force the robot
exerts on a ceiling (the contact experiments' force term in ``u_o``). The printed (73) uses
``m_d`` with another sign convention and equals the above at ``m_d = m``; the printed
saturation has slope ``1/pi`` at the origin and (76) uses ``atan`` where ``asin`` inverts
the sine that (75) commands.

Guard (not in the paper): the thrust used to invert (74) is floored at ``0.05 m g`` so a
commanded free fall cannot divide by zero; ``u_o,t`` itself is not floored.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import inv3
from aphi._validation import as_finite, as_vector, require_finite
from aphi.config.models import TrackerConfig, VehicleConfig

__all__ = [
    "PositionTracker",
    "Reference",
    "SetPoint",
    "Tracker",
    "contact_torque_feedforward",
    "position_tracker",
    "soft_saturation",
    "tracker_integral",
    "tracker_record",
]


@njit(cache=True, _nrt=False)
def soft_saturation(s: float, s_max: float) -> float:
    """``(2 s_max / pi) atan(pi s / (2 s_max))``: slope 1 at 0, bounded by ``s_max``."""
    k = 2.0 * s_max / math.pi
    return k * math.atan(s / k)


@njit(cache=True, _nrt=False)
def tracker_integral(
    p_d: np.ndarray, p: np.ndarray, K_i: np.ndarray, limit: float, dt: float,
    integral: np.ndarray, a_ff: np.ndarray,
) -> None:
    """Optional integral action of the tracker (not in the paper, 0 gains by default):
    ``a_ff = clip(K_i int(p_d - p) dt, +-limit)`` per axis, with conditional integration
    (the integral stops growing while its term is saturated) against wind-up."""
    for j in range(3):
        if K_i[j] == 0.0:
            a_ff[j] = 0.0
            continue
        e = p_d[j] - p[j]
        a = K_i[j] * integral[j]
        if abs(a) < limit or a * e < 0.0:
            integral[j] += e * dt
        a = K_i[j] * integral[j]
        a_ff[j] = min(max(a, -limit), limit)


class Tracker(NamedTuple):
    """Gains of the position tracker (one vehicle; a batch has a leading vehicle axis)."""

    K_p: np.ndarray  # (3,) 1/s^2
    K_d: np.ndarray  # (3,) 1/s
    K_i: np.ndarray  # (3,) 1/s^3
    i_max: float    # anti-windup bound (m/s^2)
    s_max: float    # sin of the tilt limit
    psi: float      # desired yaw (rad)
    ff: int         # int: contact-torque feed-forward on the attitude set point
    ff_T: np.ndarray  # (3,) its low-pass time constants per axis (s; 0: the torque as it is)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Tracker:
        """The record of ``cfg.tracker``."""
        return tracker_record(cfg.tracker)


def tracker_record(cfg: TrackerConfig) -> Tracker:
    """The record of a :class:`~aphi.config.models.TrackerConfig`."""
    return Tracker(np.ascontiguousarray(cfg.K_p_pos, dtype=float),
                   np.ascontiguousarray(cfg.K_d_pos, dtype=float),
                   np.ascontiguousarray(cfg.K_i_pos, dtype=float), float(cfg.integral_limit_mps2),
                   math.sin(cfg.tilt_limit_rad), float(cfg.psi_star_rad),
                   int(cfg.contact_torque_feedforward),
                   np.asarray(cfg.contact_torque_feedforward_time_constant_s, dtype=float))


class SetPoint(NamedTuple):
    """What the position tracker hands the attitude controller: the attitude set point and the
    outer input of (29)."""

    eta_star: np.ndarray  # (3,) rad, ZYX
    u_o: np.ndarray       # (4,) [u_o,t (N), u_o,r (3)]


class Reference(NamedTuple):
    """The tracker's reference at one instant."""

    p_d: np.ndarray   # (3,) position, world NED (m)
    v_d: np.ndarray   # (3,) velocity (m/s)
    a_ff: np.ndarray  # (3,) feed-forward acceleration (m/s^2; the integral action's)
    f_press: float    # upward force to exert on the environment (N; 0 in free flight)


@njit(cache=True, _nrt=False)
def position_tracker(trk: Tracker, m: float, g: float, q: np.ndarray, q_dot: np.ndarray,
                     ref: Reference, out: SetPoint) -> bool:
    """Write ``out.eta_star`` (3,) and ``out.u_o`` (4,) for the tracker ``trk``
    (:func:`tracker_record`), a vehicle of mass ``m`` (kg) under gravity ``g`` at ``q``,
    ``q_dot`` (6,) and the reference ``ref``; return False if the attitude makes (73)
    singular.

    ``ref.f_press`` (N) is an upward force to exert on the environment (e.g. pressing a tool
    against a ceiling): it is added to the vertical thrust demand, ``m (g - a_d,z) + f_press``."""
    p, v, eta = q[0:3], q_dot[0:3], q[3:6]
    p_d, v_d, a_ff = ref.p_d, ref.v_d, ref.a_ff
    K_p_pos, K_d_pos, s_max = trk.K_p, trk.K_d, trk.s_max
    eta_star, u_o = out.eta_star, out.u_o
    a0 = a_ff[0] + K_d_pos[0] * (v_d[0] - v[0]) + K_p_pos[0] * (p_d[0] - p[0])
    a1 = a_ff[1] + K_d_pos[1] * (v_d[1] - v[1]) + K_p_pos[1] * (p_d[1] - p[1])
    a2 = a_ff[2] + K_d_pos[2] * (v_d[2] - v[2]) + K_p_pos[2] * (p_d[2] - p[2])
    cf = math.cos(eta[0])
    ct = math.cos(eta[1])
    cp, sp = math.cos(eta[2]), math.sin(eta[2])
    cc = cf * ct
    if cc < 1e-3 or not math.isfinite(cc):
        return False
    ut = (m * (g - a2) + ref.f_press) / cc
    ut_inv = max(ut, 0.05 * m * g)
    # W^-1 with det W = -c_phi
    det = -cf
    w00, w01, w10, w11 = cf * cp, sp, cf * sp, -cp
    i00, i01, i10, i11 = w11 / det, -w01 / det, -w10 / det, w00 / det
    s_theta = -(m / ut_inv) * (i00 * a0 + i01 * a1)
    s_phi = -(m / ut_inv) * (i10 * a0 + i11 * a1)
    eta_star[0] = math.asin(soft_saturation(s_phi, s_max))
    eta_star[1] = math.asin(soft_saturation(s_theta, s_max))
    eta_star[2] = trk.psi
    u_o[0] = ut
    u_o[1] = 0.0
    u_o[2] = 0.0
    u_o[3] = 0.0
    return True


class PositionTracker:
    """Validated wrapper of :func:`position_tracker` (Sec. 4.3).

    Parameters
    ----------
    vehicle : VehicleConfig
        The vehicle (mass, gravity, the tool's lever arm).
    cfg : TrackerConfig
        The tracker's gains and limits.
    """

    def __init__(self, vehicle: VehicleConfig, cfg: TrackerConfig) -> None:
        self.m = float(vehicle.m)
        self.g = float(vehicle.g)
        self.record = tracker_record(cfg)
        """The compiled kernels' record of this tracker (:class:`Tracker`)."""

    def command(
        self,
        q: np.ndarray,
        q_dot: np.ndarray,
        p_d: np.ndarray,
        v_d: np.ndarray | None = None,
        a_ff: np.ndarray | None = None,
        f_press: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(eta_star (3,), u_o (4,))`` for the state ``q, q_dot`` and the reference.

        Parameters
        ----------
        q : ndarray
            Configuration ``[x, y, z, phi, theta, psi]`` (6, NED m and ZYX rad).
        q_dot : ndarray
            Its time derivative (6).
        p_d : ndarray
            Position reference (3, NED m).
        v_d : ndarray or None
            Velocity reference (3, m/s); None: zero.
        a_ff : ndarray or None
            Feed-forward acceleration (3, m/s^2; the integral action's output in the loop);
            None: zero.
        f_press : float
            Upward force the vehicle should exert (N; 0 in free flight).
        """
        q = as_vector("q", q, 6)
        q_dot = as_vector("q_dot", q_dot, 6)
        p_d = as_vector("p_d", p_d, 3)
        v_d = as_vector("v_d", np.zeros(3) if v_d is None else v_d, 3)
        a_ff = as_vector("a_ff", np.zeros(3) if a_ff is None else a_ff, 3)
        f_press = as_finite("f_press", f_press)
        eta_star = np.empty(3)
        u_o = np.empty(4)
        ok = position_tracker(self.record, self.m, self.g, q, q_dot,
                              Reference(p_d, v_d, a_ff, f_press), SetPoint(eta_star, u_o))
        if not ok:
            raise ValueError("tracker: c_phi c_theta is (nearly) zero; eq. (73) is singular")
        require_finite("PositionTracker.command", np.r_[eta_star, u_o])
        return eta_star, u_o


@njit(cache=True, _nrt=False)
def contact_torque_feedforward(eta_star: np.ndarray, tau_body: np.ndarray, K_p: np.ndarray,
                               tmp: np.ndarray) -> None:
    """Shift the attitude set point by the rotation that the target's attitude stiffness
    gives under the measured torque, ``eta* -= K_p^-1 tau`` (roll, pitch and yaw): the target
    (28) at rest, ``K_p (eta - eta*) = tau``, then holds the attitude the tracker asked for,
    so a press at the tool's lever arm does not tilt the thrust and push the vehicle sideways,
    and the friction at a tool tip off the yaw axis does not turn it and swing the tip across
    the slide. ``tmp``: (3, 3) scratch."""
    inv3(K_p, tmp)
    for i in range(3):
        eta_star[i] -= tmp[i, 0] * tau_body[0] + tmp[i, 1] * tau_body[1] + tmp[i, 2] * tau_body[2]
