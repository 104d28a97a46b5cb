"""Compensation of the motor lag, and the rotor-effectiveness estimate.

Each rotor follows ``tau Omega_dot = Omega_cmd - Omega`` (``tau`` = ``tau_up`` while it speeds
up, ``tau_down`` while it slows down). The IDA-PBC and pre-compensation input ``u_des(t)``
(eq. (29) with (8)) allocates to the rotor speeds ``Omega_des``; without compensation the
rotors are commanded ``Omega_des`` and lag it, which in the pitch loop mostly removes damping
(docs: actuator compensation). The compensation works in the coordinates ``s = Omega^2`` in
which the rotors' wrench is linear (``u = A s``):

    Omega_cmd = Omega_hat + tau_hat (s_des_dot - k (s_hat - s_des)) / (2 Omega_hat)

(:func:`squared_speed_command`) with ``Omega_hat`` the controller's motor model or the ESC
telemetry; for a first-order motor the error ``s - s_des`` then obeys ``e_dot = -k e``
(``k = 1 / tau_hat`` for the inverse model). ``s_des_dot`` is the derivative of the *clipped*
allocation of the whole control law (tracker and IDA-PBC) along the vehicle's predicted
*actual* motion, the plant under the input the rotors deliver (``A Omega_hat^2``) and the
controller's wrench: the law is evaluated at ``t +- h`` with the state moved by ``+- h``
times its derivative, the wrench by its low-passed slope, the reference along the segment it
is on; a central difference of the smooth law, ``h`` = 1e-5 s. Differentiated along the
target dynamics instead, the torque error had a hidden mode ``K_bar_R / N - 1 / T`` that a
transfer function cancels (docs: actuator compensation, with the closed-loop eigenvalues).

The compensated command goes through the allocation's priority saturation again (as the
wrench ``A Omega_cmd |Omega_cmd|``); when that cuts it the flag :data:`SAT_COMP` is set.

The effectiveness estimate (:func:`effectiveness_update`) compares the momentum observer's
residual with the controller's wrench through the observer's own filters and allocates with
``A diag(e_hat)`` (:func:`effective_allocation`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi.model.rotors import Rotors, Saturation

__all__ = [
    "FDI_WIDTH",
    "INVERSE_MODEL",
    "METHODS",
    "NONE",
    "ROTOR_SPEED_FEEDBACK",
    "SAT_COMP",
    "SOURCE_MODEL",
    "SOURCE_TELEMETRY",
    "Compensation",
    "compensation_record",
    "effective_allocation",
    "effectiveness_start",
    "effectiveness_update",
    "hold_command",
    "model_rotor_speed",
    "new_effectiveness_state",
    "squared_speed_command",
    "wrench_path_delay",
    "wrench_slope_time_constant",
]

NONE, INVERSE_MODEL, ROTOR_SPEED_FEEDBACK = 0, 1, 2
METHODS = {"none": NONE, "inverse_model": INVERSE_MODEL,
           "rotor_speed_feedback": ROTOR_SPEED_FEEDBACK}
SOURCE_MODEL, SOURCE_TELEMETRY = 0, 1
SAT_COMP = int(Saturation.COMPENSATION)
"""Saturation flag bit: the allocation cut the compensated command."""


@njit(cache=True, _nrt=False)
def squared_speed_command(cp: Compensation, s_des: np.ndarray, s_rate: np.ndarray,
                          omega_hat: np.ndarray, omega_floor: float, out: np.ndarray) -> None:
    """``out = Omega_cmd`` (rad/s) per rotor, in the coordinates ``s = Omega^2`` in which the
    rotors' wrench is linear (``u = A s``), from the speeds ``omega_hat`` of the model or the
    telemetry (module docstring):

        Omega_cmd = Omega_hat + tau_hat (s_des_dot - k (s_hat - s_des)) / (2 Omega_hat)

    with ``k = 1 / tau_hat`` for :data:`INVERSE_MODEL`. For a first-order motor
    ``tau s_dot = 2 Omega (Omega_cmd - Omega)`` exactly, so with ``Omega_hat = Omega`` and
    ``tau_hat = tau`` the error ``e = s - s_des`` obeys ``e_dot = -k e``: a linear, decoupled
    law in the wrench, without a small-signal step. ``tau_hat`` is the spin-up or spin-down
    constant by the sign of the requested ``s_dot``; ``omega_floor`` (the motors' lowest
    speed) only guards a reading below it. ``cp``: the compensation (method, motor
    constants, gain ``k``; :func:`compensation_record`)."""
    method, tau_up, tau_down, k = cp.method, cp.tau_up, cp.tau_down, cp.k
    for r in range(4):
        w = max(omega_hat[r], omega_floor)
        err = omega_hat[r] * omega_hat[r] - s_des[r]
        if method == INVERSE_MODEL:
            lead = s_rate[r] - err / tau_up
            tau = tau_up
            if lead < 0.0:
                lead = s_rate[r] - err / tau_down
                tau = tau_down
                if lead > 0.0:             # between the two: the rotor holds its speed
                    lead = 0.0
        else:
            lead = s_rate[r] - k * err
            tau = tau_up if lead >= 0.0 else tau_down
        out[r] = omega_hat[r] + tau * lead / (2.0 * w)


@njit(cache=True, _nrt=False)
def model_rotor_speed(omega_hat: np.ndarray, omega_cmd: np.ndarray, tau_up: float,
                      tau_down: float, dt: float) -> None:
    """Advance the controller's motor model ``omega_hat`` by ``dt`` under the held command
    (the exact solution of the first-order model over the period)."""
    for r in range(4):
        tau = tau_up if omega_cmd[r] >= omega_hat[r] else tau_down
        omega_hat[r] = omega_cmd[r] + (omega_hat[r] - omega_cmd[r]) * math.exp(-dt / tau)


class Compensation(NamedTuple):
    """The controller's motor model and compensation (one vehicle; a batch has a leading
    vehicle axis)."""

    method: int     # int: NONE, INVERSE_MODEL, ROTOR_SPEED_FEEDBACK
    tau_up: float   # s, the controller's model
    tau_down: float  # s
    k: float        # 1/s, feedback gain
    tau_w: float    # s, low-pass of the wrench slope (0: none)
    source: int     # int: SOURCE_MODEL or SOURCE_TELEMETRY
    fdi: int        # int: rotor effectiveness estimation on
    tau_e: float    # s: its low-pass
    e_min: float    # lowest effectiveness
    tau_g: float    # s: the controller's wrench's lag behind the true wrench
    gate: float     # misalignment (in effectiveness) above which the estimate holds
    dt: float       # s, the control period

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Compensation:
        """The record of ``cfg``'s actuator compensation."""
        return compensation_record(cfg)


class Residual(NamedTuple):
    """What one control period gives the effectiveness estimate."""

    u: np.ndarray       # (4,) the input held over it [u_t, u_r body]
    w_obs: np.ndarray   # (6,) the momentum observer's wrench [f world, tau body]
    w_ctrl: np.ndarray  # (6,) the controller's wrench
    b: np.ndarray       # (3,) the thrust axis R e3 of the state the controller sees


def compensation_record(cfg: Any) -> Compensation:
    """The record of an :class:`~aphi.config.models.AphiConfig`'s compensation (unset model
    values are the plant's)."""
    r, c = cfg.vehicle.rotors, cfg.actuator_compensation
    return Compensation(METHODS[c.method], r.tau_motor_s if c.tau_up_s is None else c.tau_up_s,
                        r.tau_down_s if c.tau_down_s is None else c.tau_down_s,
                        float(c.feedback_gain_per_s), wrench_slope_time_constant(cfg),
                        SOURCE_TELEMETRY if c.rotor_speed_source == "telemetry" else
                        SOURCE_MODEL, int(c.effectiveness_estimation),
                        float(c.effectiveness_time_constant_s), float(c.effectiveness_min),
                        wrench_path_delay(cfg), float(c.effectiveness_gate),
                        1.0 / cfg.rates.control_hz)


def wrench_path_delay(cfg: Any) -> float:
    """How far (s) the controller's wrench lags the true wrench at low frequency: for the
    F/T sensor the pipeline's low-pass (its group delay at DC) plus half a sample of the
    hold, otherwise half a control period (a sample against the observer's period mean)."""
    from aphi.sensing.ft_pipeline import pipeline_delay_s

    half = 0.5 / float(cfg.rates.control_hz)
    if cfg.sensing.wrench_source != "ft_sensor":
        return half
    return pipeline_delay_s(cfg.sensing.ft_pipeline, float(cfg.sensing.ft_sensor.rate_hz))


def wrench_slope_time_constant(cfg: Any) -> float:
    """The low-pass (s) on the wrench slope that the compensation follows:
    ``actuator_compensation.wrench_derivative_time_constant_s``, or by default the F/T
    pipeline's cutoff, ``1 / (2 pi f_c)``: the bandwidth in which the measured wrench is
    resolved at all (a slope beyond it, such as the jump of a stiff contact, is noise to the
    lead and asks for a torque the rotors cannot deliver)."""
    c = cfg.actuator_compensation
    if c.wrench_derivative_time_constant_s is not None:
        return float(c.wrench_derivative_time_constant_s)
    return 1.0 / (2.0 * math.pi * float(cfg.sensing.ft_pipeline.lowpass_cutoff_hz))



FDI_E, FDI_OMEGA, FDI_CMD, FDI_U, FDI_W, FDI_UF, FDI_WF, FDI_G, FDI_GATE = (
    0, 4, 8, 12, 16, 22, 26, 32, 48)
FDI_WIDTH = 49
"""Effectiveness state (offsets ``FDI_*``): the estimate (4); the controller's model of the
delivered rotor speeds (4, rad/s) and the held command (4, rad/s); the previous step's input
``u`` (4) and controller's wrench (6); the like-filtered input (4), wrench (6) and squared
speeds per wrench channel and rotor (4 x 4, row-major); the filtered misalignment (1)."""


@njit(cache=True, _nrt=False)
def _solve4(F: np.ndarray, r: np.ndarray, out: np.ndarray) -> bool:
    """``out = F^-1 r`` (4x4) by Gaussian elimination with partial pivoting on ``F[:, :4]``
    augmented by ``r`` in ``F[:, 4]`` (``F`` is overwritten); False if ``F`` is singular to
    working precision."""
    scale = 0.0
    for i in range(4):
        F[i, 4] = r[i]
        for j in range(4):
            scale = max(scale, abs(F[i, j]))
    if not scale > 0.0:
        return False
    for c in range(4):
        p = c
        for i in range(c + 1, 4):
            if abs(F[i, c]) > abs(F[p, c]):
                p = i
        if abs(F[p, c]) <= 1e-12 * scale:
            return False
        if p != c:
            for j in range(5):
                F[c, j], F[p, j] = F[p, j], F[c, j]
        for i in range(c + 1, 4):
            f = F[i, c] / F[c, c]
            for j in range(c, 5):
                F[i, j] -= f * F[c, j]
    for c in range(3, -1, -1):
        acc = F[c, 4]
        for j in range(c + 1, 4):
            acc -= F[c, j] * out[j]
        out[c] = acc / F[c, c]
    return True


@njit(cache=True, _nrt=False)
def effectiveness_start(est: np.ndarray, u: np.ndarray, w_ctrl: np.ndarray) -> None:
    """Remember the first step's input and controller's wrench (the filters start from the
    initial state, which :func:`new_effectiveness_state` set)."""
    for j in range(4):
        est[FDI_U + j] = u[j]
    for j in range(6):
        est[FDI_W + j] = w_ctrl[j]


@njit(cache=True, _nrt=False)
def effectiveness_update(comp: Compensation, rot: Rotors, K_obs: np.ndarray, est: np.ndarray,
                         sig: Residual, hold: bool, F: np.ndarray) -> None:
    """Rotor effectiveness from the momentum observer's residual, compared like-filtered.

    The momentum observer low-passes, per channel ``j`` with its gain ``K_j``, what the
    motion says acts beyond the input ``u`` it was told: the contact wrench plus the deficit
    ``u - A diag(e) s`` of the rotors (``s = Omega^2`` delivered; a thrust deficit pushes
    along ``b = R e3``, a torque deficit acts as an opposite torque). Passing the
    controller's wrench, ``u`` and ``s`` through the same filters ``L_j`` (``exp(-K_j h)``
    per step over the held values, as the observer does) makes the comparison exact for any
    motion, not only in a steady state:

        L_j(u_j) - delta_j = sum_i A_ji e_i L_j(s_i),
        delta = [b . (f_obs - L(f_ctrl)), -(tau_obs - L(tau_ctrl))],

    a 4x4 linear system for ``e`` (``F_ji = A_ji L_j(s_i)``; with equal gains on every channel
    it is ``e_i = (A^-1 r)_i / L(s_i)``). ``s`` comes from the controller's first-order motor
    model driven by the commands it sent (``est``). The one part the filters cannot align is
    the controller's wrench's own lag behind the true wrench (the F/T pipeline's delay
    ``comp.tau_g``): a wrench changing at ``w_dot`` misaligns the two paths by about
    ``tau_g w_dot``, which in effectiveness is ``eps = max_i sum_j |A^-1_ij| tau_g |w_dot_j|
    / s_i``, filtered like the observer (the misalignment stays in its memory for ``1/K``).
    The estimate (low-passed with ``tau_e``, kept in ``[e_min, 1]``) is held while ``eps``
    exceeds ``comp.gate``: a stiff touch or a bouncing contact does not move it, and while
    ``hold`` (the controller's wrench is the Lyapunov observer's, the F/T fallback: it holds
    the rotors' deficit too, which the comparison would cancel); the filters run on.
    ``F``: (6, 5) scratch; ``rot``: the controller's allocation (``A_ctrl`` and its inverse);
    ``K_obs``: the momentum observer's gains; ``sig``: the period's signals; ``comp.dt``: the
    control period."""
    A, A_inv, dt = rot.A_ctrl, rot.A_ctrl_inv, comp.dt
    u, w_obs, w_ctrl, b = sig.u, sig.w_obs, sig.w_ctrl, sig.b
    K_t = b[0] * b[0] * K_obs[0] + b[1] * b[1] * K_obs[1] + b[2] * b[2] * K_obs[2]
    # the delivered squared speeds over the period: the motor model under the held command
    s_avg = F[0, 0:4]
    for i in range(4):
        w0 = est[FDI_OMEGA + i]
        cmd = est[FDI_CMD + i]
        tau = comp.tau_up if cmd >= w0 else comp.tau_down
        w1 = cmd + (w0 - cmd) * math.exp(-dt / tau)
        est[FDI_OMEGA + i] = w1
        s_avg[i] = 0.5 * (w0 * w0 + w1 * w1)
    for j in range(4):
        a = math.exp(-(K_t if j == 0 else K_obs[2 + j]) * dt)
        est[FDI_UF + j] = a * est[FDI_UF + j] + (1.0 - a) * est[FDI_U + j]
        for i in range(4):
            g = FDI_G + 4 * j + i
            est[g] = a * est[g] + (1.0 - a) * s_avg[i]
    for j in range(6):
        a = math.exp(-K_obs[j] * dt)
        est[FDI_WF + j] = (a * est[FDI_WF + j]
                           + (1.0 - a) * 0.5 * (est[FDI_W + j] + w_ctrl[j]))
    # the misalignment of the wrench paths, in effectiveness
    v0 = abs(b[0] * (w_ctrl[0] - est[FDI_W]) + b[1] * (w_ctrl[1] - est[FDI_W + 1])
             + b[2] * (w_ctrl[2] - est[FDI_W + 2])) * comp.tau_g / dt
    eps = 0.0
    for i in range(4):
        x = abs(A_inv[i, 0]) * v0
        for j in range(1, 4):
            x += abs(A_inv[i, j] * (w_ctrl[2 + j] - est[FDI_W + 2 + j])) * comp.tau_g / dt
        eps = max(eps, x / max(est[FDI_G + i], 1.0))
    a = math.exp(-K_t * dt)
    est[FDI_GATE] = a * est[FDI_GATE] + (1.0 - a) * eps
    for j in range(4):
        est[FDI_U + j] = u[j]
    for j in range(6):
        est[FDI_W + j] = w_ctrl[j]
    if hold or est[FDI_GATE] > comp.gate:
        return
    # the residual and the regression
    r = F[1, 0:4]
    r[0] = est[FDI_UF] - (b[0] * (w_obs[0] - est[FDI_WF]) + b[1] * (w_obs[1] - est[FDI_WF + 1])
                          + b[2] * (w_obs[2] - est[FDI_WF + 2]))
    for j in range(1, 4):
        r[j] = est[FDI_UF + j] + (w_obs[2 + j] - est[FDI_WF + 2 + j])
    M = F[2:6, 0:5]
    for j in range(4):
        for i in range(4):
            M[j, i] = A[j, i] * est[FDI_G + 4 * j + i]
    e = F[0, 0:4]
    if not _solve4(M, r, e):
        return
    alpha = dt / (comp.tau_e + dt)
    for i in range(4):
        if est[FDI_G + i] < 1.0 or not np.isfinite(e[i]):
            continue
        est[FDI_E + i] += alpha * (e[i] - est[FDI_E + i])
        est[FDI_E + i] = min(1.0, max(comp.e_min, est[FDI_E + i]))


def new_effectiveness_state(A: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The effectiveness state of a vehicle starting at rotor speeds ``omega`` (rad/s) in
    free flight: estimate 1, the motor model at ``omega``, the filters in the steady state of
    the input ``A omega^2`` (the observer starts from a zero wrench)."""
    est = np.zeros(FDI_WIDTH)
    est[FDI_E:FDI_E + 4] = 1.0
    est[FDI_OMEGA:FDI_OMEGA + 4] = omega
    est[FDI_CMD:FDI_CMD + 4] = omega
    s = np.asarray(omega, dtype=float) ** 2
    est[FDI_UF:FDI_UF + 4] = np.asarray(A, dtype=float) @ s
    est[FDI_G:FDI_G + 16] = np.tile(s, 4)
    return est


@njit(cache=True, _nrt=False)
def effective_allocation(A: np.ndarray, A_inv: np.ndarray, est: np.ndarray,
                         A_eff: np.ndarray, A_eff_inv: np.ndarray) -> None:
    """The controller's rotor model with the estimate: ``A_eff = A diag(e_hat)`` and
    ``A_eff^-1 = diag(1 / e_hat) A^-1``. Allocating with it commands a weak rotor faster
    within the motors' own speed limits, through the allocation's priority saturation
    (roll and pitch before thrust before yaw), not by clipping one rotor afterwards."""
    for i in range(4):
        e = est[FDI_E + i]
        for j in range(4):
            A_eff[j, i] = A[j, i] * e
            A_eff_inv[i, j] = A_inv[i, j] / e


@njit(cache=True, _nrt=False)
def hold_command(est: np.ndarray, omega_cmd: np.ndarray) -> None:
    """Remember the rotor-speed command held over the next period (the estimate's motor
    model follows it)."""
    for i in range(4):
        est[FDI_CMD + i] = omega_cmd[i]
