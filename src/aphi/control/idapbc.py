"""IDA-PBC input, paper eq. (29), with the Remark 1 gain mapping (26).

    u_i  = u_es + u_di + u_w + u_o
    u_es = G+ (dH/dq - M M_d^-1 dH_d/dq)                      energy shaping (20)
    u_di = -K_v G^T M^-T M_d^T dH_d/dp_bar                    damping injection (24)
    u_w  = G+ M M_d^-1 (I - M_d M^-1) w_ext                   wrench compensation (27)
    K_v  = diag(k_T, K_R),  k_T = (m/m_d)^2 k_bar_T,  K_R = N^-1 (K_bar_R - k_d N) N^-1

with ``dH_d/dp_bar = q_dot`` (derivations). The rows are computed literally from the PH operators of
:mod:`aphi.model.port_hamiltonian`; in closed form they are (derivations)
``u_es = [0, -N^-1 K_p eta_e]``, ``u_di = [k_T (m_d/m) e3^T R^T p_dot, -K_R N eta_dot]``,
``u_w = [-(m/m_d - 1) e3^T R^T f_ext, (N^-1 - I) tau_ext]``. The physical plant input is then
``[u_t, u_r] = [u_i,t, precompensation(u_i,r)]`` (8).

Applied to the plant (6)-(7), the closed loop is exactly (derivations, eq. 28):
``N eta_dd = -K_p eta_e - K_bar_R eta_d + tau_ext + N u_o,r`` and
``m_d p_dd = m_d g e3 - k_bar_T P p_d + P f + (m_d/m)(I-P) f - (m_d/m) R e3 u_o,t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi._validation import as_vector
from aphi.config.models import IdaPbcConfig, VehicleConfig
from aphi.control.precompensation import precompensation
from aphi.control.tracker import SetPoint
from aphi.model.frames import attitude_is_regular, check_attitude
from aphi.model.plant import Body
from aphi.model.port_hamiltonian import (
    desired_hamiltonian_grad_q,
    desired_inertia_apply,
    desired_inertia_inv_apply,
    hamiltonian_grad_q,
    inertia_apply,
    inertia_inv_apply,
    input_map_pinv,
    input_map_transpose,
    port_power,
    thrust_axis,
)

__all__ = [
    "CONTROLLER_TMP_ROWS", "ROW_U_DI", "ROW_U_ES", "ROW_U_I", "ROW_U_O", "ROW_U_W",
    "Controller", "IdaPbc", "IdaPbcComponents", "controller_body", "controller_record",
    "damping_injection_input", "energy_shaping_input", "idapbc_components",
    "idapbc_plant_input", "port_power", "wrench_compensation_input",
]

ROW_U_ES, ROW_U_DI, ROW_U_W, ROW_U_O, ROW_U_I = 0, 1, 2, 3, 4
"""Rows of the (5, 4) components array."""

CONTROLLER_TMP_ROWS = 6 + 12
"""Rows of the (rows, 6) scratch of :func:`idapbc_plant_input`."""


class Controller(NamedTuple):
    """IDA-PBC with the controller's own model of the vehicle (one vehicle; a batch has a
    leading vehicle axis): what the control step and the energy monitor use."""

    m: float        # the controller's mass (kg)
    g: float        # m/s^2
    J: np.ndarray   # (3, 3) the controller's M_qr
    J_inv: np.ndarray  # (3, 3)
    m_d: float      # kg
    N: np.ndarray   # (3, 3)
    N_inv: np.ndarray  # (3, 3)
    K_p: np.ndarray  # (3, 3)
    K_bar_R: np.ndarray  # (3, 3)
    K_R: np.ndarray  # (3, 3) Remark 1
    k_d: float      # 1/s
    k_T: float      # Remark 1
    k_bar_T: float  # N s/m
    # N, N_inv, K_bar_R and K_R are scheduled by the variable impedance: the loop reads them
    # from the state (SimState.gains declares it), these are their values at the start

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Controller:
        """The record of ``cfg.vehicle`` and ``cfg.idapbc``."""
        return controller_record(cfg.vehicle, cfg.idapbc)


@njit(cache=True, _nrt=False, inline="always")
def controller_body(c: Controller) -> Body:
    """The controller's model of the rigid body (its mass, gravity and inertia) as a
    :class:`~aphi.model.plant.Body`, for the plant kernels the controller evaluates."""
    return Body(c.m, c.g, c.J, c.J_inv)


@njit(cache=True, _nrt=False)
def energy_shaping_input(c: Controller, q: np.ndarray, b: np.ndarray, eta_star: np.ndarray,
                         out: np.ndarray, tmp: np.ndarray) -> None:
    """(20): ``u_es = G+ (dH/dq - M M_d^-1 dH_d/dq)``; ``b = R e3``. ``tmp``: >= (4, 6)."""
    gH, gHd, a6, c6 = tmp[0], tmp[1], tmp[2], tmp[3]
    hamiltonian_grad_q(c.m, c.g, gH)
    desired_hamiltonian_grad_q(q, eta_star, c.m_d, c.g, c.K_p, gHd)
    desired_inertia_inv_apply(c.m_d, c.N_inv, gHd, a6)
    inertia_apply(c.m, a6, c6)
    for i in range(6):
        a6[i] = gH[i] - c6[i]
    input_map_pinv(b, a6, out)


@njit(cache=True, _nrt=False)
def damping_injection_input(c: Controller, q_dot: np.ndarray, b: np.ndarray, out: np.ndarray,
                            tmp: np.ndarray) -> None:
    """(24): ``u_di = -K_v G^T M^-T M_d^T q_dot`` (``M``, ``M_d`` symmetric). ``tmp``: >= (3, 6).
    """
    a6, c6, r4 = tmp[0], tmp[1], tmp[2, :4]
    K_R = c.K_R
    desired_inertia_apply(c.m_d, c.N, q_dot, a6)
    inertia_inv_apply(c.m, a6, c6)
    input_map_transpose(b, c6, r4)
    out[0] = -c.k_T * r4[0]
    for i in range(3):
        out[1 + i] = -(K_R[i, 0] * r4[1] + K_R[i, 1] * r4[2] + K_R[i, 2] * r4[3])


@njit(cache=True, _nrt=False)
def wrench_compensation_input(c: Controller, w_ext: np.ndarray, b: np.ndarray, out: np.ndarray,
                              tmp: np.ndarray) -> None:
    """(27): ``u_w = G+ M M_d^-1 (I - M_d M^-1) w_ext``. ``tmp``: scratch, >= (2, 6)."""
    a6 = tmp[0]
    c6 = tmp[1]
    inertia_inv_apply(c.m, w_ext, a6)
    desired_inertia_apply(c.m_d, c.N, a6, c6)
    for i in range(6):
        c6[i] = w_ext[i] - c6[i]
    desired_inertia_inv_apply(c.m_d, c.N_inv, c6, a6)
    inertia_apply(c.m, a6, c6)
    input_map_pinv(b, c6, out)


@njit(cache=True, _nrt=False)
def idapbc_components(c: Controller, q: np.ndarray, q_dot: np.ndarray, w_ext: np.ndarray,
                      sp: SetPoint, out: np.ndarray, tmp: np.ndarray) -> None:
    """Write the rows ``u_es, u_di, u_w, u_o, u_i`` (each ``[thrust N, torque-like 3]``) of (29)
    into ``out`` (5, 4), for the controller ``c`` at the measured ``q``, ``q_dot`` (6,) and the
    set point ``sp``. ``w_ext = [f world, tau body]`` is the wrench the controller uses.
    ``tmp``: scratch >= (5, 6)."""
    b = tmp[4, :3]
    thrust_axis(q[3:6], b)
    energy_shaping_input(c, q, b, sp.eta_star, out[0], tmp)
    damping_injection_input(c, q_dot, b, out[1], tmp)
    wrench_compensation_input(c, w_ext, b, out[2], tmp)
    copy_into(out[3], sp.u_o)
    for j in range(4):
        out[4, j] = out[0, j] + out[1, j] + out[2, j] + out[3, j]


@njit(cache=True, _nrt=False)
def idapbc_plant_input(c: Controller, q: np.ndarray, q_dot: np.ndarray, w_ext: np.ndarray,
                       sp: SetPoint, comps: np.ndarray, u: np.ndarray, tmp: np.ndarray) -> bool:
    """IDA-PBC (29) then pre-compensation (8): physical input ``u = [u_t, u_r body]`` (4,) of
    the controller ``c`` (:func:`controller_record`) at the measured ``q``, ``q_dot`` (6,),
    the wrench it uses ``w_ext`` (6,) and the set point ``sp``; ``comps`` (5, 4) receives the
    rows of (29) (:func:`idapbc_components`).

    Returns False (and writes nothing sensible) when the attitude is singular or a result is
    not finite; the caller must then not apply ``u``. ``tmp``: scratch
    ``(CONTROLLER_TMP_ROWS, 6)`` (nothing is allocated).
    """
    eta = q[3:6]
    if not attitude_is_regular(eta):
        return False
    idapbc_components(c, q, q_dot, w_ext, sp, comps, tmp)
    ur = tmp[5, :3]
    precompensation(controller_body(c), c.k_d, eta, q_dot[3:6], comps[4, 1:4],
                    w_ext[3:6], ur, tmp[6:])
    u[0] = comps[4, 0]
    u[1], u[2], u[3] = ur[0], ur[1], ur[2]
    for i in range(4):
        if not np.isfinite(u[i]):
            return False
    return True


@dataclass(frozen=True)
class IdaPbcComponents:
    """The pieces of (29), each ``[thrust (N), Euler-coordinate torque (3)]``, and the physical
    plant input ``u = [u_t, u_r body]``. Item access (``parts["u_es"]``) works too.

    Attributes
    ----------
    u_es : ndarray
        Energy shaping (4).
    u_di : ndarray
        Damping injection (4).
    u_w : ndarray
        External-wrench compensation (4).
    u_o : ndarray
        The outer (tracker's) input (4).
    u_i : ndarray
        Their sum, the IDA-PBC input of (29) (4).
    u : ndarray
        The physical plant input after the pre-compensation (8), ``[u_t (N), u_r body (N m)]``."""

    u_es: np.ndarray
    u_di: np.ndarray
    u_w: np.ndarray
    u_o: np.ndarray
    u_i: np.ndarray
    u: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.__dataclass_fields__:
            raise KeyError(name)
        return getattr(self, name)

    def keys(self) -> list[str]:
        return list(self.__dataclass_fields__)


class IdaPbc:
    """IDA-PBC controller for a quadrotor (paper Sec. 2.3), exact pre-compensation included.

    >>> from aphi import load_config, IdaPbc
    >>> cfg = load_config("paper")
    >>> ctrl = IdaPbc(cfg.vehicle, cfg.idapbc)
    >>> u = ctrl.input(q, q_dot, w_ext, eta_star, u_o)      # [u_t, u_r body]  # doctest: +SKIP

    Arguments: ``q = [x, y, z, phi, theta, psi]`` (NED m, rad), ``q_dot`` its derivative,
    ``w_ext = [f world N, tau body N m]``, ``eta_star`` (3,) rad, ``u_o`` (4,).

    Parameters
    ----------
    vehicle : VehicleConfig
        The vehicle as the controller models it (mass, inertia, gravity).
    gains : IdaPbcConfig
        The target's gains (``m_d``, ``N``, ``K_p``, ``K_bar_R``, ``k_d``, ``k_bar_T``).
    """

    def __init__(self, vehicle: VehicleConfig, gains: IdaPbcConfig) -> None:
        self.vehicle = vehicle
        self.gains = gains
        self.record = controller_record(vehicle, gains)
        """The compiled kernels' record of this controller (:class:`Controller`)."""

    def _args(self, q, q_dot, w_ext, eta_star, u_o):  # type: ignore[no-untyped-def]
        q = as_vector("q", q, 6)
        q_dot = as_vector("q_dot", q_dot, 6)
        w_ext = as_vector("w_ext", w_ext, 6)
        eta_star = as_vector("eta_star", eta_star, 3)
        u_o = as_vector("u_o", u_o, 4)
        check_attitude(q[3:6], "q[3:6]")
        return q, q_dot, w_ext, eta_star, u_o

    def components(
        self,
        q: np.ndarray,
        q_dot: np.ndarray,
        w_ext: np.ndarray,
        eta_star: np.ndarray,
        u_o: np.ndarray | None = None,
    ) -> IdaPbcComponents:
        """All pieces of (29) and the physical input.

        Parameters
        ----------
        q : ndarray
            Configuration ``[x, y, z, phi, theta, psi]`` (6, NED m and ZYX rad).
        q_dot : ndarray
            Its time derivative (6, m/s and rad/s).
        w_ext : ndarray
            The external wrench the controller compensates, ``[f world (N), tau body (N m)]``.
        eta_star : ndarray
            The attitude set point (3, rad).
        u_o : ndarray or None
            The outer input ``[u_o,t (N), u_o,r (3)]`` of (29) (the tracker's); None: zero.
        """
        if u_o is None:
            u_o = np.zeros(4)
        q, q_dot, w_ext, eta_star, u_o = self._args(q, q_dot, w_ext, eta_star, u_o)
        comps = np.empty((5, 4))
        u = np.empty(4)
        ok = idapbc_plant_input(self.record, q, q_dot, w_ext, SetPoint(eta_star, u_o), comps, u,
                                np.empty((CONTROLLER_TMP_ROWS, 6)))
        if not ok:
            raise FloatingPointError("IDA-PBC produced a non-finite input; refusing to return it")
        return IdaPbcComponents(
            u_es=comps[0].copy(), u_di=comps[1].copy(), u_w=comps[2].copy(),
            u_o=comps[3].copy(), u_i=comps[4].copy(), u=u,
        )

    def input(
        self,
        q: np.ndarray,
        q_dot: np.ndarray,
        w_ext: np.ndarray,
        eta_star: np.ndarray,
        u_o: np.ndarray | None = None,
    ) -> np.ndarray:
        """Physical plant input ``[u_t (N), u_r (body, N m)]`` (4,).

        Parameters
        ----------
        q : ndarray
            Configuration ``[x, y, z, phi, theta, psi]`` (6, NED m and ZYX rad).
        q_dot : ndarray
            Its time derivative (6, m/s and rad/s).
        w_ext : ndarray
            The external wrench the controller compensates, ``[f world (N), tau body (N m)]``.
        eta_star : ndarray
            The attitude set point (3, rad).
        u_o : ndarray or None
            The outer input ``[u_o,t (N), u_o,r (3)]`` of (29) (the tracker's); None: zero.
        """
        return self.components(q, q_dot, w_ext, eta_star, u_o).u


def controller_record(vehicle: VehicleConfig, gains: IdaPbcConfig) -> Controller:
    """The record of a vehicle (the controller's model) and its IDA-PBC gains."""
    J = np.ascontiguousarray(vehicle.M_qr, dtype=float)
    N = np.ascontiguousarray(gains.N, dtype=float)
    return Controller(float(vehicle.m), float(vehicle.g), J, np.linalg.inv(J), float(gains.m_d),
                      N, np.linalg.inv(N), np.ascontiguousarray(gains.K_p, dtype=float),
                      np.ascontiguousarray(gains.K_bar_R, dtype=float),
                      np.ascontiguousarray(gains.K_R, dtype=float),
                      float(gains.k_d), float(gains.k_T(vehicle.m)), float(gains.k_bar_T))

