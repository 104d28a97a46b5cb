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
    "compensated_command",
    "compensation_at",
    "compensation_record",
    "effectiveness_update",
    "model_rotor_speed",
    "rotor_speed_rate",
    "target_acceleration",
]

NONE, INVERSE_MODEL, ROTOR_SPEED_FEEDBACK = 0, 1, 2
METHODS = {"none": NONE, "inverse_model": INVERSE_MODEL,
           "rotor_speed_feedback": ROTOR_SPEED_FEEDBACK}
SOURCE_MODEL, SOURCE_TELEMETRY = 0, 1
SAT_COMP = 8
"""Saturation flag bit: the allocation cut the compensated command."""


@njit(cache=True, _nrt=False)
def target_acceleration(q_dot: np.ndarray, eta: np.ndarray, eta_star: np.ndarray,
                        w: np.ndarray, u_o: np.ndarray, b: np.ndarray, m: float, g: float,
                        m_d: float, N_inv: np.ndarray, K_p: np.ndarray, K_bar_R: np.ndarray,
                        k_bar_T: float, out: np.ndarray) -> None:
    """``out = q_ddot`` (6) of the closed loop (28) (derivations):

        N eta_dd   = -K_p (eta - eta*) - K_bar_R eta_d + tau + N u_o,r
        m_d p_dd   = m_d g e3 - k_bar_T P p_d + P f + (m_d/m)(I - P) f - (m_d/m) b u_o,t

    with ``P = b b^T`` (``b = R e3``), ``w = [f world, tau body]``; ``q_dot = [p_d, eta_d]``."""
    bp = b[0] * q_dot[0] + b[1] * q_dot[1] + b[2] * q_dot[2]
    bf = b[0] * w[0] + b[1] * w[1] + b[2] * w[2]
    for j in range(3):
        out[j] = (-(k_bar_T / m_d) * b[j] * bp + b[j] * bf / m_d
                  + (w[j] - b[j] * bf) / m - b[j] * u_o[0] / m)
    out[2] += g
    r0 = -(K_p[0, 0] * (eta[0] - eta_star[0]) + K_p[0, 1] * (eta[1] - eta_star[1])
           + K_p[0, 2] * (eta[2] - eta_star[2]))
    r1 = -(K_p[1, 0] * (eta[0] - eta_star[0]) + K_p[1, 1] * (eta[1] - eta_star[1])
           + K_p[1, 2] * (eta[2] - eta_star[2]))
    r2 = -(K_p[2, 0] * (eta[0] - eta_star[0]) + K_p[2, 1] * (eta[1] - eta_star[1])
           + K_p[2, 2] * (eta[2] - eta_star[2]))
    r0 -= K_bar_R[0, 0] * q_dot[3] + K_bar_R[0, 1] * q_dot[4] + K_bar_R[0, 2] * q_dot[5]
    r1 -= K_bar_R[1, 0] * q_dot[3] + K_bar_R[1, 1] * q_dot[4] + K_bar_R[1, 2] * q_dot[5]
    r2 -= K_bar_R[2, 0] * q_dot[3] + K_bar_R[2, 1] * q_dot[4] + K_bar_R[2, 2] * q_dot[5]
    r0 += w[3]
    r1 += w[4]
    r2 += w[5]
    for j in range(3):
        out[3 + j] = N_inv[j, 0] * r0 + N_inv[j, 1] * r1 + N_inv[j, 2] * r2 + u_o[1 + j]


@njit(cache=True, _nrt=False)
def rotor_speed_rate(A_inv: np.ndarray, u_dot: np.ndarray, omega_des: np.ndarray,
                     out: np.ndarray) -> None:
    """``out = dOmega_des/dt = (A^-1 du/dt) / (2 Omega_des)`` (rad/s^2) per rotor."""
    for r in range(4):
        s = 0.0
        for c in range(4):
            s += A_inv[r, c] * u_dot[c]
        out[r] = s / (2.0 * max(omega_des[r], 1e-9))


@njit(cache=True, _nrt=False)
def compensated_command(method: int, omega_des: np.ndarray, omega_rate: np.ndarray,
                        omega_hat: np.ndarray, tau_up: float, tau_down: float, k: float,
                        out: np.ndarray) -> None:
    """``out = Omega_cmd`` (rad/s) of :data:`INVERSE_MODEL` or :data:`ROTOR_SPEED_FEEDBACK`
    (module docstring); the time constant is the one of the direction the rotor is sent."""
    for r in range(4):
        if method == ROTOR_SPEED_FEEDBACK:
            lead = omega_rate[r] - k * (omega_hat[r] - omega_des[r])
            base = omega_hat[r]
        else:
            lead = omega_rate[r]
            base = omega_des[r]
        tau = tau_up if lead >= 0.0 else tau_down
        out[r] = base + tau * lead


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
                        float(c.feedback_gain_per_s), float(c.wrench_derivative_time_constant_s),
                        SOURCE_TELEMETRY if c.rotor_speed_source == "telemetry" else
                        SOURCE_MODEL, int(c.effectiveness_estimation),
                        float(c.effectiveness_time_constant_s), float(c.effectiveness_min))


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
