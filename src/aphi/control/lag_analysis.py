"""The pitch axis as a 1-DOF model with a first-order motor: why the lag costs the commanded
inertia and damping, and what the compensation restores (docs: actuator compensation).

At hover (``T = I``) IDA-PBC with the pre-compensation (8) asks for the torque (derivations, (28))

    tau_des = (J / N) (tau_e - D theta_dot - K (theta - theta*)) - tau_e

so that ``J theta_dd = tau_des + tau_e`` becomes ``N theta_dd + D theta_dot + K theta = tau_e``.
The rotors deliver ``tau_a`` with ``T tau_a_dot = tau_cmd - tau_a`` (small signals about hover:
the torque lags like the rotor speeds). Without compensation ``tau_cmd = tau_des`` and the
apparent dynamic stiffness ``tau_e / theta`` is

    Z(s) = (N s^2 (1 + T s) + D s + K) / (1 + (N/J) T s)
         = K + (D - K a) s + (N - D a + K a^2) s^2 + O(s^3),    a = N T / J

(:func:`apparent_inertia_damping`): the lag mostly removes damping, ``K N T / J``; with the
paper's numbers and big ``N`` it leaves 30 % of ``D`` at 30 ms and makes it negative at 50 ms.
The inverse model ``tau_cmd = tau_des + tau_hat tau_des_dot`` gives back ``Z = K + D s + N s^2``
exactly when ``tau_hat = T``, whichever acceleration ``tau_des_dot`` is taken along: the
*target's* (28), ``theta_dd = (tau_e - D theta_dot - K theta) / N``, or the *predicted actual*
one, ``theta_dd = (tau_hat_a + tau_e) / J`` with ``tau_hat_a`` the torque the controller's motor
model says the rotors deliver. The transfer function cannot tell them apart, but the loop's
state space can (:func:`state_matrix`): along the target, the torque error ``e = tau_a -
tau_des`` obeys ``e_dot = (D / N - 1 / T) e``, a pole that a zero of the same place cancels in
``Z`` and that grows whenever ``T > N / D`` (26.7 ms for ``N = 0.004``); along the predicted
motion ``e_dot = -e / T`` for every ``N`` and ``T``. aphi differentiates along the predicted
motion. Rotor-speed feedback on the controller's model, ``tau_cmd = tau_hat_a + tau_hat
(tau_des_dot - k (tau_hat_a - tau_des))``, has the same structure with ``1 / T`` replaced by
``k``; on measured speeds it reaches ``tau_a = tau_des`` also when ``tau_hat != T`` at low
frequency.

:func:`simulate_pitch` solves the 1-DOF model for a torque input and :func:`identify` fits it
as :func:`aphi.experiments.metrics.identify_axis` fits a flight log: together they predict the
identified ``N`` of the hover-push experiment on the motors.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["PitchModel", "apparent_inertia_damping", "dynamic_stiffness", "identify",
           "simulate_pitch", "state_matrix"]


@dataclass(frozen=True)
class PitchModel:
    """1-DOF pitch: physical inertia ``J`` (kg m^2), target ``N``, ``D`` (N m s/rad),
    ``K`` (N m/rad); motor time constant ``T`` (s); compensation ``method`` (``none``,
    ``inverse_model``, ``rotor_speed_feedback`` on measured speeds with gain ``k``) with the
    controller's ``tau_hat`` (None: ``T``)."""

    J: float
    N: float
    D: float
    K: float
    T: float
    method: str = "none"
    tau_hat: float | None = None
    k: float = 100.0

    @property
    def th(self) -> float:
        return self.T if self.tau_hat is None else self.tau_hat


def apparent_inertia_damping(m: PitchModel) -> tuple[float, float]:
    """Low-frequency ``(N_app, D_app)`` of ``Z(s) = K + D_app s + N_app s^2 + ...`` without
    compensation (module docstring)."""
    a = m.N * m.T / m.J
    return m.N - m.D * a + m.K * a * a, m.D - m.K * a


def dynamic_stiffness(m: PitchModel, s: complex) -> complex:
    """``tau_e / theta`` of the 1-DOF loop at the Laplace variable ``s``.

    With ``tau_des = c1_e tau_e + c1_th theta`` and the controller's derivative (target
    acceleration, the wrench slope ``s tau_e``) ``tau_des_dot = c2_e tau_e + c2_th theta``, the
    delivered torque is ``tau_a = A_e tau_e + A_th theta`` with ``A = (c1 + tau_hat c2) /
    (1 + T s)`` (inverse model), ``A = tau_hat (c2 + k c1) / (T s + tau_hat k)`` (feedback on
    measured speeds) or ``A = c1 / (1 + T s)`` (none); then ``J s^2 theta = tau_a + tau_e``."""
    J, N, D, K, T, th = m.J, m.N, m.D, m.K, m.T, m.th
    r = J / N
    c1_e, c1_th = r - 1.0, -r * (D * s + K)
    c2_e = s * (r - 1.0) - r * D / N
    c2_th = r * (D * (D * s + K) / N - K * s)
    if m.method == "none":
        a_e, a_th = c1_e / (1.0 + T * s), c1_th / (1.0 + T * s)
    elif m.method == "inverse_model":
        a_e = (c1_e + th * c2_e) / (1.0 + T * s)
        a_th = (c1_th + th * c2_th) / (1.0 + T * s)
    elif m.method == "rotor_speed_feedback":
        den = T * s + th * m.k
        a_e = th * (c2_e + m.k * c1_e) / den
        a_th = th * (c2_th + m.k * c1_th) / den
    else:
        raise ValueError(f"unknown method {m.method!r}")
    return complex((J * s * s - a_th) / (1.0 + a_e))


def _command(m: PitchModel, along: str, theta: float, omega: float, tau_a: float,
             tau_m: float, te: float, te_dot: float) -> float:
    """The commanded torque of ``m.method`` with the derivative taken ``along`` the target
    (28) or the predicted actual motion (``tau_m``: the controller's model of the delivered
    torque)."""
    J, N, D, K, th, k = m.J, m.N, m.D, m.K, m.th, m.k
    des = (J / N) * (te - D * omega - K * theta) - te
    if m.method == "none":
        return des
    acc = (te - D * omega - K * theta) / N if along == "target" else (tau_m + te) / J
    des_dot = (J / N) * (te_dot - D * acc - K * omega) - te_dot
    if m.method == "inverse_model":
        return des + th * des_dot
    if m.method == "rotor_speed_feedback":
        return tau_a + th * (des_dot - k * (tau_a - des))
    raise ValueError(f"unknown method {m.method!r}")


def state_matrix(m: PitchModel, along: str = "predicted") -> np.ndarray:
    """``A`` of the 1-DOF loop ``z_dot = A z`` without input, ``z = [theta, theta_dot, tau_a,
    tau_m]`` (``tau_m``: the controller's motor model, ``tau_hat tau_m_dot = tau_cmd -
    tau_m``), with the compensation's derivative taken ``along`` ``"target"`` (the target
    dynamics (28)) or ``"predicted"`` (the predicted actual motion). Its eigenvalues are the
    loop's modes, cancelled ones included (the module docstring)."""
    if along not in ("target", "predicted"):
        raise ValueError(f"along must be 'target' or 'predicted', got {along!r}")

    def f(z: np.ndarray) -> np.ndarray:
        theta, omega, tau_a, tau_m = z
        cmd = _command(m, along, theta, omega, tau_a, tau_m, 0.0, 0.0)
        return np.array([omega, tau_a / m.J, (cmd - tau_a) / m.T, (cmd - tau_m) / m.th])

    return np.column_stack([f(e) for e in np.eye(4)])


def simulate_pitch(m: PitchModel, t: np.ndarray, tau_e: Callable[[float], float],
                   tau_e_dot: Callable[[float], float], along: str = "predicted"
                   ) -> np.ndarray:
    """``[theta, theta_dot, tau_a]`` at the times ``t`` (from rest) of the 1-DOF loop under
    the external torque ``tau_e(t)`` (N m), solved with a tight-tolerance ODE solver. The
    compensations see ``tau_e_dot`` (the wrench slope) and take their derivative ``along`` the
    target or the predicted motion (:func:`state_matrix`)."""
    from scipy.integrate import solve_ivp

    def f(time: float, y: np.ndarray) -> np.ndarray:
        theta, omega, tau_a, tau_m = y
        te = tau_e(time)
        cmd = _command(m, along, theta, omega, tau_a, tau_m, te, tau_e_dot(time))
        return np.array([omega, (tau_a + te) / m.J, (cmd - tau_a) / m.T, (cmd - tau_m) / m.th])

    sol = solve_ivp(f, (float(t[0]), float(t[-1])), np.zeros(4), t_eval=t, method="LSODA",
                    rtol=1e-10, atol=1e-13, max_step=1e-3)
    return np.asarray(sol.y.T)[:, :3]


def identify(t: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray, tau_e: np.ndarray
             ) -> tuple[float, float, float]:
    """``(N, D, K)`` of the least-squares fit ``tau_e = N theta_dd + D theta_dot + K theta``
    with the central difference of ``theta_dot``, as the experiments identify a log."""
    dt = float(t[1] - t[0])
    dd = (theta_dot[2:] - theta_dot[:-2]) / (2.0 * dt)
    A = np.column_stack([dd, theta_dot[1:-1], theta[1:-1]])
    coef, *_ = np.linalg.lstsq(A, tau_e[1:-1], rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])
