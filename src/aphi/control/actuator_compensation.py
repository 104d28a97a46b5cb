"""Compensation of the motor lag: the rotors produce the IDA-PBC input despite first-order
motors (:class:`~aphi.config.models.ActuatorCompensationConfig`).

Each rotor follows ``tau Omega_dot = Omega_cmd - Omega`` (``tau`` = ``tau_up`` while it speeds
up, ``tau_down`` while it slows down). The IDA-PBC and pre-compensation input ``u_des(t)``
(eq. (29) with (8)) allocates to the rotor speeds ``Omega_des = sqrt(A^-1 u_des)``; without
compensation the rotors are commanded ``Omega_des`` and lag it, which in the pitch loop mostly
removes damping (docs: actuator compensation). Two methods:

* **inverse actuator model** — ``Omega_cmd = Omega_des + tau_hat dOmega_des/dt``: if the model
  is right, ``e = Omega - Omega_des`` obeys ``tau e_dot = -e`` and the rotors produce
  ``u_des`` exactly once the initial error has decayed;
* **rotor-speed feedback** (backstepping on the rotor speeds) —
  ``Omega_cmd = Omega_hat + tau_hat (dOmega_des/dt - k (Omega_hat - Omega_des))`` with
  ``Omega_hat`` the rotor speeds measured by the ESC telemetry or from the controller's own
  motor model: then ``e_dot = -k e`` (measured speeds also absorb an error of ``tau_hat``).
  With ``k = 1 / tau_hat`` and the model as source it is the inverse model.

``dOmega_des/dt = (A^-1 du_des/dt) / (2 Omega_des)``, and ``du_des/dt`` is the time derivative
of the whole control law (tracker and IDA-PBC) along the target dynamics (28): the law is
evaluated at ``t +- h`` with the state moved by ``+- h`` times its derivative (``q_dot``
measured, ``q_ddot`` of the closed loop (28)) and the wrench by ``+- h`` times its slope (the
source's own output over the last control period: for the F/T sensor the low-passed pipeline
output), a central difference of the smooth law with ``h`` = 1e-5 s, exact to O(h^2): the
chain rule, not a difference of noisy signals over time.

The compensated command ``Omega_cmd`` goes through the allocation's priority saturation
again (as the wrench ``A Omega_cmd |Omega_cmd|``); when that cuts it the flag
:data:`SAT_COMP` is set.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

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
    "apply_effectiveness",
    "compensation_at",
    "compensation_record",
    "effectiveness_update",
    "model_rotor_speed",
    "squared_speed_command",
    "wrench_slope_time_constant",
]

NONE, INVERSE_MODEL, ROTOR_SPEED_FEEDBACK = 0, 1, 2
METHODS = {"none": NONE, "inverse_model": INVERSE_MODEL,
           "rotor_speed_feedback": ROTOR_SPEED_FEEDBACK}
SOURCE_MODEL, SOURCE_TELEMETRY = 0, 1
SAT_COMP = 8
"""Saturation flag bit: the allocation cut the compensated command."""


@njit(cache=True, _nrt=False)
def squared_speed_command(method: int, s_des: np.ndarray, s_rate: np.ndarray,
                          omega_hat: np.ndarray, omega_floor: float, tau_up: float,
                          tau_down: float, k: float, out: np.ndarray) -> None:
    """``out = Omega_cmd`` (rad/s) per rotor, in the coordinates ``s = Omega^2`` in which the
    rotors' wrench is linear (``u = A s``), from the speeds ``omega_hat`` of the model or the
    telemetry (module docstring):

        Omega_cmd = Omega_hat + tau_hat (s_des_dot - k (s_hat - s_des)) / (2 Omega_hat)

    with ``k = 1 / tau_hat`` for :data:`INVERSE_MODEL`. For a first-order motor
    ``tau s_dot = 2 Omega (Omega_cmd - Omega)`` exactly, so with ``Omega_hat = Omega`` and
    ``tau_hat = tau`` the error ``e = s - s_des`` obeys ``e_dot = -k e``: a linear, decoupled
    law in the wrench, without a small-signal step. ``tau_hat`` is the spin-up or spin-down
    constant by the sign of the requested ``s_dot``; ``omega_floor`` (the motors' lowest
    speed) only guards a reading below it."""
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

    method: Any     # int: NONE, INVERSE_MODEL, ROTOR_SPEED_FEEDBACK
    tau_up: Any     # s, the controller's model
    tau_down: Any   # s
    k: Any          # 1/s, feedback gain
    tau_w: Any      # s, low-pass of the wrench slope (0: none)
    source: Any     # int: SOURCE_MODEL or SOURCE_TELEMETRY
    fdi: Any        # int: rotor effectiveness estimation on
    tau_e: Any      # s: its low-pass
    e_min: Any      # lowest effectiveness


def compensation_record(cfg: Any) -> Compensation:
    """The record of an :class:`~aphi.config.models.AphiConfig`'s compensation (unset model
    values are the plant's)."""
    r, c = cfg.vehicle.rotors, cfg.actuator_compensation
    return Compensation(METHODS[c.method], r.tau_motor_s if c.tau_up_s is None else c.tau_up_s,
                        r.tau_down_s if c.tau_down_s is None else c.tau_down_s,
                        float(c.feedback_gain_per_s), wrench_slope_time_constant(cfg),
                        SOURCE_TELEMETRY if c.rotor_speed_source == "telemetry" else
                        SOURCE_MODEL, int(c.effectiveness_estimation),
                        float(c.effectiveness_time_constant_s), float(c.effectiveness_min))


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


@njit(cache=True)
def compensation_at(b: Any, i: int) -> Compensation:
    return Compensation(b.method[i], b.tau_up[i], b.tau_down[i], b.k[i], b.tau_w[i],
                        b.source[i], b.fdi[i], b.tau_e[i], b.e_min[i])


FDI_WIDTH = 12
"""Effectiveness state: estimate (4), the previous step's nominal and commanded rotor speeds
(4 + 4, rad/s)."""


@njit(cache=True, _nrt=False)
def effectiveness_update(comp: Compensation, A_inv: np.ndarray, est: np.ndarray,
                         w_obs: np.ndarray, w_ctrl: np.ndarray, b: np.ndarray,
                         dt: float) -> None:
    """Rotor effectiveness from the momentum observer's residual.

    The observer models the plant with the input the controller believes applied,
    ``u = A Omega_nom^2``; the rotors apply ``A diag(e) Omega_cmd^2``. What the observer sees
    beyond the controller's own wrench ``w_ctrl`` is then the deficit
    ``delta = [b . (f_obs - f_ctrl), -(tau_obs - tau_ctrl)]`` (a thrust deficit pushes along
    ``b = R e3``, a torque deficit acts as an opposite torque), and
    ``A^-1 delta = Omega_nom^2 - e Omega_cmd^2`` per rotor, so
    ``e_i = (Omega_nom,i^2 - (A^-1 delta)_i) / Omega_cmd,i^2``, low-passed with ``tau_e``
    and kept in ``[e_min, 1]``. ``est``: (FDI_WIDTH,) state."""
    d0 = (b[0] * (w_obs[0] - w_ctrl[0]) + b[1] * (w_obs[1] - w_ctrl[1])
          + b[2] * (w_obs[2] - w_ctrl[2]))
    d1, d2, d3 = w_ctrl[3] - w_obs[3], w_ctrl[4] - w_obs[4], w_ctrl[5] - w_obs[5]
    a = dt / (comp.tau_e + dt)
    for i in range(4):
        x = A_inv[i, 0] * d0 + A_inv[i, 1] * d1 + A_inv[i, 2] * d2 + A_inv[i, 3] * d3
        w2c = est[8 + i] * est[8 + i]
        if w2c < 1.0:
            continue
        e = (est[4 + i] * est[4 + i] - x) / w2c
        est[i] += a * (e - est[i])
        est[i] = min(1.0, max(comp.e_min, est[i]))


@njit(cache=True, _nrt=False)
def apply_effectiveness(est: np.ndarray, omega_cmd: np.ndarray, w2_max: float) -> None:
    """Command each rotor ``Omega / sqrt(e_hat)`` (its thrust back to the nominal), at most
    ``sqrt(w2_max)``; remember the nominal and the commanded speeds in ``est``."""
    top = np.sqrt(w2_max)
    for i in range(4):
        est[4 + i] = omega_cmd[i]
        omega_cmd[i] = min(top, omega_cmd[i] / np.sqrt(est[i]))
        est[8 + i] = omega_cmd[i]
