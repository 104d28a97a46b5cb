"""Rotors: the constant map from squared rotor speeds to ``[u_t, u_r]`` (paper Fig. 1), its
inverse with a saturation strategy, and first-order motor dynamics.

Rotor ``i`` at ``r_i`` (body frame, FRD) produces a thrust ``f_i = c_f Omega_i^2`` along
``-z_B`` and a drag torque ``s_i c_t Omega_i^2`` about ``z_B`` (``s_i = +-1``, alternating
spin), so ``[u_t, u_r] = A Omega^2`` with the columns ``A_i = [c_f, c_f r_i x (-e3)... ]``:

    u_t = sum f_i,   u_r,x = -sum y_i f_i,   u_r,y = sum x_i f_i,   u_r,z = sum s_i c_t Omega_i^2

``+`` layout: rotors front, right, back, left at arm ``d_p``; ``x`` layout: at 45 degrees.

**Saturation strategy** when ``A^-1 u`` leaves ``[Omega_min^2, Omega_max^2]``: the thrust and
the roll/pitch torques keep priority and the yaw torque is scaled down first (the largest
feasible factor in [0, 1]); if that is not enough the roll/pitch torques are scaled down too;
if the thrust alone is out of range, the squared speeds are clipped. The returned flag says
what was done (bits: 1 yaw reduced, 2 roll/pitch reduced, 4 thrust clipped).

Motor dynamics: ``Omega_dot = (Omega_cmd - Omega) / tau`` per rotor, with separate time
constants for spinning up and down.
"""

from __future__ import annotations

import math
from enum import IntFlag
from typing import Any, NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "SAT_RP", "SAT_THRUST", "SAT_YAW", "Rotors", "Saturation", "Telemetry", "allocate",
    "allocation_matrix", "motor_derivative", "rotor_wrench", "rotors_record", "telemetry_record",
]


class Saturation(IntFlag):
    """Bits of the logged ``saturation`` (what the allocation's priority saturation cut in a
    control step; the kernels set plain ints, the ``SAT_*`` constants)."""

    YAW = 1
    """The yaw torque was cut."""
    ROLL_PITCH = 2
    """The roll and pitch torques were scaled."""
    THRUST = 4
    """The thrust was clipped."""
    COMPENSATION = 8
    """The actuator compensation's command was cut
    (:data:`aphi.control.actuator_compensation.SAT_COMP`)."""


SAT_YAW, SAT_RP, SAT_THRUST = int(Saturation.YAW), int(Saturation.ROLL_PITCH), \
    int(Saturation.THRUST)


def allocation_matrix(layout: str, arm_m: float, c_f: float, c_t: float,
                      spin_first: int = 1) -> np.ndarray:
    """``A`` (4x4) with ``[u_t, u_r] = A Omega^2`` (rotor order: front, right, back, left for
    ``plus``; front-right, back-right, back-left, front-left for ``x``)."""
    if layout == "plus":
        angles = np.deg2rad([0.0, 90.0, 180.0, 270.0])
    elif layout == "x":
        angles = np.deg2rad([45.0, 135.0, 225.0, 315.0])
    else:
        raise ValueError(f"layout must be 'plus' or 'x', got {layout!r}")
    A = np.zeros((4, 4))
    for i, a in enumerate(angles):
        x, y = arm_m * math.cos(a), arm_m * math.sin(a)
        s = spin_first * (1 if i % 2 == 0 else -1)
        A[:, i] = [c_f, -y * c_f, x * c_f, s * c_t]
    return A


@njit(cache=True, _nrt=False)
def rotor_wrench(A: np.ndarray, omega: np.ndarray, out: np.ndarray) -> None:
    """``out = [u_t, u_r] = A Omega^2``."""
    for r in range(4):
        s = 0.0
        for i in range(4):
            s += A[r, i] * omega[i] * omega[i]
        out[r] = s


@njit(cache=True, _nrt=False)
def _max_scale(base: np.ndarray, d: np.ndarray, lo: float, hi: float) -> float:
    """Largest ``s`` in [0, 1] with ``lo <= base + s d <= hi`` (``base`` feasible)."""
    s = 1.0
    for i in range(4):
        v = base[i] + d[i]
        if v > hi and d[i] > 0.0:
            s = min(s, (hi - base[i]) / d[i])
        elif v < lo and d[i] < 0.0:
            s = min(s, (lo - base[i]) / d[i])
    return max(0.0, s)


@njit(cache=True, _nrt=False)
def allocate(A_inv: np.ndarray, u: np.ndarray, w_min: float, w_max: float,
             omega_cmd: np.ndarray, tmp: np.ndarray) -> int:
    """Rotor speed commands ``omega_cmd`` (rad/s) for the input ``u``; returns the saturation
    flag (0: ``u`` is produced exactly). ``w_min``, ``w_max``: bounds of ``Omega^2``;
    ``tmp``: (3, 4) scratch."""
    base = tmp[0]
    rp = tmp[1]
    yaw = tmp[2]
    for i in range(4):
        base[i] = A_inv[i, 0] * u[0]
        rp[i] = A_inv[i, 1] * u[1] + A_inv[i, 2] * u[2]
        yaw[i] = A_inv[i, 3] * u[3]
    exact = True
    for i in range(4):
        w2 = base[i] + rp[i] + yaw[i]
        if w2 < w_min or w2 > w_max:
            exact = False
    if exact:
        for i in range(4):
            omega_cmd[i] = math.sqrt(base[i] + rp[i] + yaw[i])
        return 0
    flag = 0
    thrust_ok = True
    for i in range(4):
        if base[i] < w_min or base[i] > w_max:
            thrust_ok = False
    if not thrust_ok:
        flag |= SAT_THRUST
        # the thrust scaled until every rotor's share is within the bounds: still a pure
        # thrust when the shares differ (an allocation with an effectiveness estimate); the
        # same as clipping each share when they are equal
        lo, hi = 0.0, math.inf
        for i in range(4):
            if base[i] > 0.0:
                lo = max(lo, w_min / base[i])
                hi = min(hi, w_max / base[i])
        if hi >= lo and math.isfinite(hi):
            sc = min(max(1.0, lo), hi)
            for i in range(4):
                base[i] *= sc
        for i in range(4):
            base[i] = min(max(base[i], w_min), w_max)
    s_rp = _max_scale(base, rp, w_min, w_max)
    if s_rp < 1.0:
        flag |= SAT_RP
    for i in range(4):
        base[i] += s_rp * rp[i]
    s_yaw = _max_scale(base, yaw, w_min, w_max)
    if s_yaw < 1.0:
        flag |= SAT_YAW
    for i in range(4):
        w2 = min(max(base[i] + s_yaw * yaw[i], w_min), w_max)
        omega_cmd[i] = math.sqrt(w2)
    return flag


@njit(cache=True, _nrt=False)
def motor_derivative(omega: np.ndarray, omega_cmd: np.ndarray, tau_up: float,
                     tau_down: float, out: np.ndarray) -> None:
    """First-order motor dynamics ``Omega_dot = (Omega_cmd - Omega) / tau`` with ``tau`` =
    ``tau_up`` while the rotor speeds up and ``tau_down`` while it slows down (s)."""
    for i in range(4):
        d = omega_cmd[i] - omega[i]
        out[i] = d / (tau_up if d >= 0.0 else tau_down)


@njit(cache=True, _nrt=False)
def rotor_fault(faults: np.ndarray, n: int, t: float, i: int) -> tuple[float, bool]:
    """``(effectiveness, stuck)`` of rotor ``i`` at time ``t`` from the fault rows
    ``faults[:n]`` ``[rotor, t0, t1, effectiveness, stuck]``."""
    e, stuck = 1.0, False
    for k in range(n):
        if int(faults[k, 0]) == i and faults[k, 1] <= t < faults[k, 2]:
            e *= faults[k, 3]
            if faults[k, 4] != 0.0:
                stuck = True
    return e, stuck


@njit(cache=True, _nrt=False)
def faulted_rotor_wrench(A: np.ndarray, faults: np.ndarray, n: int, t: float,
                         omega: np.ndarray, out: np.ndarray) -> None:
    """``out = A diag(e(t)) Omega^2``: the rotors' wrench with their effectiveness at ``t``
    (:func:`rotor_wrench` when there is no fault)."""
    if n == 0:
        rotor_wrench(A, omega, out)
        return
    for r in range(4):
        out[r] = 0.0
    for i in range(4):
        e, _ = rotor_fault(faults, n, t, i)
        w2 = e * omega[i] * omega[i]
        for r in range(4):
            out[r] += A[r, i] * w2


@njit(cache=True, _nrt=False)
def faulted_motor_derivative(omega: np.ndarray, omega_cmd: np.ndarray, tau_up: float,
                             tau_down: float, faults: np.ndarray, n: int, t: float,
                             out: np.ndarray) -> None:
    """:func:`motor_derivative` with stuck rotors frozen (derivative 0) while their fault
    lasts."""
    motor_derivative(omega, omega_cmd, tau_up, tau_down, out)
    if n == 0:
        return
    for i in range(4):
        _, stuck = rotor_fault(faults, n, t, i)
        if stuck:
            out[i] = 0.0


class Rotors(NamedTuple):
    """Rotors, motors and the controller's allocation (one vehicle; a batch has a leading
    vehicle axis)."""

    enabled: int    # int: the rotor model is on
    A: np.ndarray   # (4, 4) the plant's [u_t, u_r] = A Omega^2
    A_ctrl: np.ndarray  # (4, 4) the controller's A
    A_ctrl_inv: np.ndarray  # (4, 4)
    w2_min: float   # Omega_min^2
    w2_max: float   # Omega_max^2
    tau_up: float   # s
    tau_down: float  # s
    faults: np.ndarray  # (F, 5) [rotor, t0, t1, effectiveness, stuck]
    n_faults: int   # int

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Rotors:
        """The record of ``cfg.vehicle`` and ``cfg.actuator_compensation``."""
        return rotors_record(cfg.vehicle, cfg.actuator_compensation)


class Telemetry(NamedTuple):
    """ESC telemetry of the rotor speeds (one vehicle; a batch has a leading vehicle axis)."""

    enabled: int    # int
    div: int        # int: control steps per sample
    noise: float    # rad/s
    delay: int      # int: control steps

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Telemetry:
        """The record of ``cfg.vehicle.rotors`` at the control rate."""
        return telemetry_record(cfg.vehicle.rotors, cfg.rates.control_hz)


def rotors_record(vehicle: Any, comp: Any) -> Rotors:
    """The plant's rotors (``vehicle.rotors``) and the controller's allocation (its own
    ``c_f``, ``c_t`` from :class:`~aphi.config.models.ActuatorCompensationConfig` where set)."""
    r = vehicle.rotors
    A = allocation_matrix(r.layout, r.arm_m, r.c_f, r.c_t, r.spin_first)
    A_c = allocation_matrix(r.layout, r.arm_m, r.c_f if comp.c_f is None else comp.c_f,
                            r.c_t if comp.c_t is None else comp.c_t, r.spin_first)
    faults = np.zeros((max(1, len(r.faults)), 5))
    for k, f in enumerate(r.faults):
        faults[k] = (f.rotor, f.start_s, f.start_s + f.duration_s, f.effectiveness,
                     float(f.stuck))
    return Rotors(int(r.enabled), A, A_c, np.linalg.inv(A_c), r.omega_min_radps ** 2,
                  r.omega_max_radps ** 2, float(r.tau_motor_s), float(r.tau_down_s), faults,
                  len(r.faults))


def telemetry_record(rotors: Any, control_hz: float) -> Telemetry:
    t = rotors.telemetry
    if not t.enabled:
        return Telemetry(0, 1, 0.0, 0)
    return Telemetry(1, round(control_hz / t.rate_hz), float(t.noise_std_radps),
                     round(t.delay_s * control_hz))


