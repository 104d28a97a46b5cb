"""External-wrench observers: the paper's Lyapunov observer (56)-(64) and the generalized-
momentum observer of Ruggiero et al. / Tomic and Haddadin as a baseline.

**Lyapunov observer** (derivations, (57)-(63)). In ``q = [p, eta]`` the Lagrange dynamics are
``w_q = B q_dd + C q_dot + g - G u`` with

    B = diag(m I3, T^-T M_qr T^-1)       (the printed T^T M_qr T is for the inverse map)
    C q_dot = [0, T^-T (w x M_qr w - M_qr T^-1 Tdot w)],   g = [-m g e3, 0]
    G u = [-u_t R e3, T^-T u_r],   w_q = [f_ext, T^-T tau_ext]

and (58), (63)-(64) with ``gamma = c_o q_dot``, ``L = c_o B^-1`` (``w_hat = Psi + gamma``, not
its derivative) give ``w_hat_dot = L (w_q - w_hat)``: for a constant wrench the error obeys
``e_dot = -c_o B^-1 e`` exactly. The rotational channel is about ``m / M_qr ~ 100`` times
faster than the translational one for the same ``c_o``.

*Discretization.* Over a control period ``h`` with the input ``u`` held, the observer is
integrated exactly for a constant ``L`` (exponential integrator):

    w_hat+ = E w_hat + (I - E) y,    E = expm(-L h),
    y = B (q_dot+ - q_dot)/h + C q_dot + g - G u        (model terms at the midpoint)

``y`` is the one-step generalized-force measurement that ``gamma = c_o q_dot`` forms
implicitly in (63). ``E`` has its eigenvalues in (0, 1) for any positive gain, so the
discrete observer is stable at any ``c_o`` and any rate (forward Euler is not for
``c_o h / B_min > 2``). Per-axis gains ``L = diag(c) B^-1`` are handled through the symmetric
``diag(c)^1/2 B^-1 diag(c)^1/2``.

**Momentum observer** (baseline). With the physical momenta ``m v`` (world) and ``M_qr w``
(body): ``r_dot = K (w - r)`` per channel, the same exponential update with
``y = [m (v+ - v)/h - m g e3 + u_t R e3,  M_qr (w+ - w)/h + w x M_qr w - u_r]``; the error of
each channel decays as ``exp(-K t)``, whatever the inertia.

Both estimate ``w_ext = [f world, tau body]`` and use their own model parameters (which may
differ from the plant's: ``ObserverConfig.mass_error``, ``inertia_error``).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import inv3, sym_eig3
from aphi._validation import as_vector, require_finite
from aphi.config.models import ObserverConfig, VehicleConfig
from aphi.model.frames import (
    attitude_is_regular,
    check_attitude,
    cross,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    matvec3,
)
from aphi.model.port_hamiltonian import thrust_axis

__all__ = [
    "Measured", "MomentumObserver", "ObserverParams", "WrenchObserver", "lyapunov_observer_update",
    "momentum_observer_update", "observer_dynamics_terms", "observer_record",
]


class ObserverParams(NamedTuple):
    """Both wrench observers with their own model of the vehicle (one vehicle; a batch has a
    leading vehicle axis)."""

    lyap: int       # int: the Lyapunov observer runs
    c_o: np.ndarray  # (6,)
    mom: int        # int: the momentum observer runs
    K: np.ndarray   # (6,) 1/s
    m: float        # kg, the observers' mass
    J: np.ndarray   # (3, 3), their inertia
    g: float        # m/s^2, their gravity

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> ObserverParams:
        """The observers the scenario uses (the Lyapunov one also as the F/T sensor's fallback,
        the momentum one also for the effectiveness estimation)."""
        sens = cfg.sensing
        return observer_record(
            sens.feeds("observer", scenario.sensing)
            or (sens.ft_fallback.enabled and sens.feeds("ft_sensor", scenario.sensing)),
            sens.feeds("momentum_observer", scenario.sensing)
            or cfg.actuator_compensation.effectiveness_estimation,
            cfg.vehicle, sens.observer)


def observer_record(lyap: bool, mom: bool, vehicle: VehicleConfig, cfg: ObserverConfig
                    ) -> ObserverParams:
    return ObserverParams(int(lyap), cfg.gains("c_o"), int(mom), cfg.gains("momentum_gain"),
                          float(vehicle.m) * (1.0 + cfg.mass_error),
                          np.asarray(vehicle.M_qr, dtype=float) * (1.0 + cfg.inertia_error),
                          float(vehicle.g))


class Measured(NamedTuple):
    """The generalized coordinates and their rates measured at one control instant."""

    q: np.ndarray      # (6,) [p world NED (m), eta ZYX (rad)]
    q_dot: np.ndarray  # (6,) [v world (m/s), eta_dot (rad/s)]


@njit(cache=True, _nrt=False)
def observer_dynamics_terms(obs: ObserverParams, q: np.ndarray, q_dot: np.ndarray,
                            u: np.ndarray, B_r: np.ndarray, F: np.ndarray, tmp: np.ndarray
                            ) -> None:
    """Rotational block ``B_r = T^-T M_qr T^-1`` (3, 3) and ``F = C q_dot + g - G u`` (6,)
    of (56)-(57) (the corrected forms of the derivations) in the observers' model ``obs``.
    ``tmp``: scratch >= (12, 3)."""
    m, g, J = obs.m, obs.g, obs.J
    eta = q[3:6]
    eta_dot = q_dot[3:6]
    Ti = tmp[0:3]
    Td = tmp[3:6]
    M1 = tmp[6:9]
    v = tmp[9]
    w = tmp[10]
    a = tmp[11]
    euler_rate_matrix_inv(eta, Ti)
    euler_rate_matrix_dot(eta, eta_dot, Td)
    for i in range(3):       # M1 = M_qr T^-1
        for j in range(3):
            M1[i, j] = J[i, 0] * Ti[0, j] + J[i, 1] * Ti[1, j] + J[i, 2] * Ti[2, j]
    for i in range(3):       # B_r = T^-T M_qr T^-1
        for j in range(3):
            B_r[i, j] = Ti[0, i] * M1[0, j] + Ti[1, i] * M1[1, j] + Ti[2, i] * M1[2, j]
    matvec3(Ti, eta_dot, w)                  # omega
    matvec3(J, w, v)
    cross(w, v, a)                           # w x M_qr w
    matvec3(Td, w, v)                        # Tdot w
    for i in range(3):                       # a - M_qr T^-1 Tdot w
        a[i] -= M1[i, 0] * v[0] + M1[i, 1] * v[1] + M1[i, 2] * v[2]
    for i in range(3):                       # F_rot = T^-T (a - u_r)
        F[3 + i] = Ti[0, i] * (a[0] - u[1]) + Ti[1, i] * (a[1] - u[2]) + Ti[2, i] * (a[2] - u[3])
    thrust_axis(eta, v)
    for i in range(3):                       # F_trans = -m g e3 + u_t R e3
        F[i] = u[0] * v[i]
    F[2] -= m * g


@njit(cache=True, _nrt=False)
def _exp_gain_apply(
    Bsym: np.ndarray, c: np.ndarray, h: float, target: np.ndarray, est: np.ndarray,
    tmp: np.ndarray,
) -> None:
    """``est <- E est + (I - E) target`` with ``E = expm(-diag(c) Bsym^-1 h)`` (3, 3), through
    the symmetric ``diag(c)^1/2 Bsym^-1 diag(c)^1/2`` and its eigen-decomposition.
    ``tmp``: scratch >= (7, 6)."""
    S, Binv = tmp[0:3, 0:3], tmp[0:3, 3:6]
    inv3(Bsym, Binv)
    for i in range(3):
        for j in range(3):
            S[i, j] = math.sqrt(c[i]) * Binv[i, j] * math.sqrt(c[j])
    lam, V = tmp[3, 3:6], tmp[4:7, 0:3]
    sym_eig3(S, lam, V, tmp[4:7, 3:6])
    # e = est - target in the scaled coordinates diag(c)^-1/2 e
    d = tmp[3, 0:3]
    for i in range(3):
        d[i] = (est[i] - target[i]) / math.sqrt(c[i])
    for i in range(3):
        s = 0.0
        for k in range(3):
            ek = math.exp(-lam[k] * h)
            s += V[i, k] * ek * (V[0, k] * d[0] + V[1, k] * d[1] + V[2, k] * d[2])
        est[i] = target[i] + math.sqrt(c[i]) * s


@njit(cache=True, _nrt=False)
def lyapunov_observer_update(obs: ObserverParams, prev: Measured, now: Measured, u: np.ndarray,
                             h: float, w_q: np.ndarray, w_hat: np.ndarray, tmp: np.ndarray
                             ) -> bool:
    """Advance the generalized estimate ``w_q`` (6) over ``[t0, t0 + h]`` from the sample
    ``prev`` to ``now`` (``u`` held) and write ``w_hat = [f world, tau body]`` at ``now``.
    Returns False at a singular attitude. ``tmp``: scratch >= (20, 6)."""
    q0, q_dot0, q1, q_dot1 = prev.q, prev.q_dot, now.q, now.q_dot
    m, c_o = obs.m, obs.c_o
    if not (attitude_is_regular(q0[3:6]) and attitude_is_regular(q1[3:6])):
        return False
    qm = tmp[0]
    qdm = tmp[1]
    F = tmp[2]
    y = tmp[3]
    for i in range(6):
        qm[i] = 0.5 * (q0[i] + q1[i])
        qdm[i] = 0.5 * (q_dot0[i] + q_dot1[i])
    B_r = tmp[4:7, 0:3]
    observer_dynamics_terms(obs, qm, qdm, u, B_r, F, tmp[7:19, 0:3])
    for i in range(3):
        y[i] = m * (q_dot1[i] - q_dot0[i]) / h + F[i]
        s = 0.0
        for j in range(3):
            s += B_r[i, j] * (q_dot1[3 + j] - q_dot0[3 + j])
        y[3 + i] = s / h + F[3 + i]
    for i in range(3):                       # translational channel: B = m I
        e = math.exp(-c_o[i] / m * h)
        w_q[i] = e * w_q[i] + (1.0 - e) * y[i]
    _exp_gain_apply(B_r, c_o[3:6], h, y[3:6], w_q[3:6], tmp[7:14])
    # outputs: force world, tau_ext = T^T w_q,rot at q1
    T = tmp[7:10, 0:3]
    euler_rate_matrix(q1[3:6], T)
    for i in range(3):
        w_hat[i] = w_q[i]
        w_hat[3 + i] = T[0, i] * w_q[3] + T[1, i] * w_q[4] + T[2, i] * w_q[5]
    return True


@njit(cache=True, _nrt=False)
def momentum_observer_update(obs: ObserverParams, prev: Measured, now: Measured, u: np.ndarray,
                             h: float, w_hat: np.ndarray, tmp: np.ndarray) -> bool:
    """Advance the momentum-observer estimate ``w_hat = [f world, tau body]`` over one step
    ``h`` from the sample ``prev`` to ``now`` (``u`` held), in the observers' model ``obs``."""
    q0, q_dot0, q1, q_dot1 = prev.q, prev.q_dot, now.q, now.q_dot
    m, g, J, K = obs.m, obs.g, obs.J, obs.K
    if not (attitude_is_regular(q0[3:6]) and attitude_is_regular(q1[3:6])):
        return False
    Ti = tmp[0:3, 0:3]
    w0 = tmp[3, 0:3]
    w1 = tmp[3, 3:6]
    wm = tmp[4, 0:3]
    Jw = tmp[4, 3:6]
    gyro = tmp[5, 0:3]
    b = tmp[5, 3:6]
    qm = tmp[6]
    euler_rate_matrix_inv(q0[3:6], Ti)
    matvec3(Ti, q_dot0[3:6], w0)
    euler_rate_matrix_inv(q1[3:6], Ti)
    matvec3(Ti, q_dot1[3:6], w1)
    for i in range(3):
        wm[i] = 0.5 * (w0[i] + w1[i])
        qm[3 + i] = 0.5 * (q0[3 + i] + q1[3 + i])
    matvec3(J, wm, Jw)
    cross(wm, Jw, gyro)
    thrust_axis(qm[3:6], b)
    for i in range(3):
        y = m * (q_dot1[i] - q_dot0[i]) / h + u[0] * b[i] - (m * g if i == 2 else 0.0)
        e = math.exp(-K[i] * h)
        w_hat[i] = e * w_hat[i] + (1.0 - e) * y
    for i in range(3):
        yr = (J[i, 0] * (w1[0] - w0[0]) + J[i, 1] * (w1[1] - w0[1])
              + J[i, 2] * (w1[2] - w0[2])) / h + gyro[i] - u[1 + i]
        e = math.exp(-K[3 + i] * h)
        w_hat[3 + i] = e * w_hat[3 + i] + (1.0 - e) * yr
    return True


class _ObserverBase:
    def __init__(self, vehicle: VehicleConfig, dt: float, mass_error: float,
                 inertia_error: float) -> None:
        from aphi._validation import as_finite

        dt = as_finite("dt", dt)
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self.dt = dt
        mass_error = as_finite("mass_error", mass_error)
        inertia_error = as_finite("inertia_error", inertia_error)
        self.m = float(vehicle.m) * (1.0 + mass_error)
        self.g = float(vehicle.g)
        self.J = np.ascontiguousarray(vehicle.M_qr, dtype=float) * (1.0 + inertia_error)
        self.w_hat = np.zeros(6)
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self._tmp = np.empty((20, 6))

    @staticmethod
    def _gains(name: str, value: float | np.ndarray) -> np.ndarray:
        from aphi._validation import real_array

        arr = real_array(name, value, "a positive number or 6 positive numbers"
                          ).astype(np.float64)
        if arr.ndim == 0:
            arr = np.full(6, float(arr))
        if arr.shape != (6,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(f"{name} must be a positive number or 6 positive numbers, "
                             f"got {value!r}")
        return arr

    def _args(self, q, q_dot, u):  # type: ignore[no-untyped-def]
        q = as_vector("q", q, 6)
        q_dot = as_vector("q_dot", q_dot, 6)
        u = as_vector("u", u, 4)
        check_attitude(q[3:6], "q[3:6]")
        return q, q_dot, u


class WrenchObserver(_ObserverBase):
    """The paper's Lyapunov wrench observer (63)-(64), stable for any positive gain.

    >>> obs = WrenchObserver(cfg.vehicle, c_o=10.0, dt=1e-3)   # doctest: +SKIP
    >>> w_hat = obs.update(q, q_dot, u)   # u applied over the last step; [f world, tau body]

    The first call only stores the state (no step to integrate yet) and returns the initial
    estimate (``w_hat0``, default 0). ``mass_error``/``inertia_error`` set the observer's own
    model ``m_hat = (1 + mass_error) m``, ``M_qr_hat = (1 + inertia_error) M_qr``.

    Parameters
    ----------
    vehicle : VehicleConfig
        The vehicle the observer models.
    c_o : float or ndarray
        Observer gain (1/s, > 0; a scalar or one per wrench component).
    dt : float
        Time between calls of :meth:`update` (s).
    mass_error : float
        Relative error of the observer's mass (``m_hat = (1 + mass_error) m``).
    inertia_error : float
        Relative error of its inertia (``M_qr_hat = (1 + inertia_error) M_qr``).
    w_hat0 : ndarray or None
        Initial estimate ``[f world, tau body]`` (6); None: zero.
    """

    def __init__(self, vehicle: VehicleConfig, c_o: float | np.ndarray = 10.0,
                 dt: float = 1e-3, mass_error: float = 0.0, inertia_error: float = 0.0,
                 w_hat0: np.ndarray | None = None) -> None:
        super().__init__(vehicle, dt, mass_error, inertia_error)
        self.c_o = self._gains("c_o", c_o)
        self.record = ObserverParams(1, self.c_o, 0, np.ones(6), self.m, self.J, self.g)
        """The compiled kernel's record of this observer (:class:`ObserverParams`)."""
        self.w_q = np.zeros(6)
        if w_hat0 is not None:
            self.w_hat = as_vector("w_hat0", w_hat0, 6).copy()
            self.w_q = self.w_hat.copy()   # at T = I; corrected on the first update

    @classmethod
    def from_config(cls, vehicle: VehicleConfig, cfg: ObserverConfig, dt: float
                    ) -> WrenchObserver:
        return cls(vehicle, cfg.gains("c_o"), dt, cfg.mass_error, cfg.inertia_error)

    def update(self, q: np.ndarray, q_dot: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The estimate ``[f world (N), tau body (N m)]`` after the step to ``(q, q_dot)``
        under the input ``u`` applied over it. Inputs are checked (shapes, finite numbers,
        the Euler singularity); a step whose result would not be finite raises
        FloatingPointError and leaves the observer as it was.

        Parameters
        ----------
        q : ndarray
            Configuration at the end of the step (6, NED m and ZYX rad).
        q_dot : ndarray
            Its time derivative (6).
        u : ndarray
            The plant input applied over the step, ``[u_t (N), u_r body (N m)]`` (4).
        """
        q, q_dot, u = self._args(q, q_dot, u)
        w_q, w_hat = self.w_q.copy(), self.w_hat.copy()
        if self._prev is None:
            T = np.empty((3, 3))
            euler_rate_matrix(q[3:6], T)
            w_q[3:] = np.linalg.solve(T.T, w_hat[3:])    # tau = T^T w_q,rot
        else:
            lyapunov_observer_update(self.record, Measured(*self._prev), Measured(q, q_dot), u,
                                     self.dt, w_q, w_hat, self._tmp)
        require_finite("WrenchObserver.update", np.r_[w_q, w_hat])
        self.w_q, self.w_hat = w_q, w_hat
        self._prev = (q, q_dot)
        return self.w_hat.copy()


class MomentumObserver(_ObserverBase):
    """Generalized-momentum observer (Ruggiero et al. 2014; Tomic and Haddadin 2014),
    the baseline, with the interface of :class:`WrenchObserver`; gains ``K`` in 1/s.

    Parameters
    ----------
    vehicle : VehicleConfig
        The vehicle the observer models.
    gain : float or ndarray
        Gains ``K`` (1/s, > 0; a scalar or one per wrench component).
    dt : float
        Time between calls of :meth:`update` (s).
    mass_error : float
        Relative error of the observer's mass.
    inertia_error : float
        Relative error of its inertia.
    """

    def __init__(self, vehicle: VehicleConfig, gain: float | np.ndarray = 10.0,
                 dt: float = 1e-3, mass_error: float = 0.0, inertia_error: float = 0.0) -> None:
        super().__init__(vehicle, dt, mass_error, inertia_error)
        self.K = self._gains("gain", gain)
        self.record = ObserverParams(0, np.ones(6), 1, self.K, self.m, self.J, self.g)
        """The compiled kernel's record of this observer (:class:`ObserverParams`)."""

    @classmethod
    def from_config(cls, vehicle: VehicleConfig, cfg: ObserverConfig, dt: float
                    ) -> MomentumObserver:
        return cls(vehicle, cfg.gains("momentum_gain"), dt, cfg.mass_error, cfg.inertia_error)

    def update(self, q: np.ndarray, q_dot: np.ndarray, u: np.ndarray) -> np.ndarray:
        """As :meth:`WrenchObserver.update`.

        Parameters
        ----------
        q : ndarray
            Configuration at the end of the step (6, NED m and ZYX rad).
        q_dot : ndarray
            Its time derivative (6).
        u : ndarray
            The plant input applied over the step, ``[u_t (N), u_r body (N m)]`` (4).
        """
        q, q_dot, u = self._args(q, q_dot, u)
        w_hat = self.w_hat.copy()
        if self._prev is not None:
            momentum_observer_update(self.record, Measured(*self._prev), Measured(q, q_dot), u,
                                     self.dt, w_hat, self._tmp)
        require_finite("MomentumObserver.update", w_hat)
        self.w_hat = w_hat
        self._prev = (q, q_dot)
        return self.w_hat.copy()
