"""Fixed-step RK4 of the physical plant under a held input, with the energy quadratures.

The integrated state is ``[plant x (12), E_in, E_diss, E_abs, Omega (4), E_act]``: the energy
supplied through the ports of Proposition 2, the energy dissipated by ``R_d``, the integral of
the absolute supplied power, all along the *true* motion and the *true* external wrench, so
that ``H_d(t) - H_d(0) = E_in - E_diss + W_ref + residual`` where ``W_ref`` is the work of the
moving set point and the residual is what the sampled controller (zero-order hold), any
mismatch between the controller's and the plant's wrench, and the actuators add. With the
rotor model, ``E_act`` books the actuator port: the rotors produce ``u_a = A Omega^2`` instead
of the held IDA-PBC input ``u``, which adds to ``dH_d/dt`` (derivations, (28) with ``u + du``)

    P_act = -(m_d/m) (u_a,t - u_t) b^T p_dot + eta_dot^T N T M_qr^-1 (u_a,r - u_r)

so ``H_d(t) - H_d(0) = E_in - E_diss + W_ref + E_act`` up to the zero-order hold.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aphi.model.frames import euler_trig, rotation_from_trig
from aphi.model.plant import Body, add_point_wrench, plant_derivative_trig
from aphi.model.port_hamiltonian import desired_dissipation_power, port_power
from aphi.model.rotors import (
    faulted_motor_derivative,
    faulted_rotor_wrench,
)
from aphi.sim.contact import Contact, tip_contact_force
from aphi.sim.disturbances import Schedule, scheduled_wrench
from aphi.sim.params import NXS, EnergyMonitor, Held, Plant

__all__ = ["FIRST_STAGE_ROW", "WORK_ROWS", "closed_loop_derivative", "rk4_step",
           "true_derivative", "true_wrench"]


@njit(cache=True, _nrt=False, inline="always")
def _add_contact(contact: Contact, x: np.ndarray, R: np.ndarray, w: np.ndarray,
                 tmp: np.ndarray) -> None:
    """Tool-tip contact: add its wrench to ``w`` (CoM) and ``tmp[6]`` (tip); ``tmp[9]`` gets
    ``[fx, fy, fz (world), f_n, delta]``. Inlined into the derivative: a call at each of the
    four RK4 stages cost the interaction loop 13 % (benchmarks/speed_guard.py)."""
    r = contact.r_tip
    p_tip = tmp[8, 0:3]
    v_tip = tmp[8, 3:6]
    w0 = x[10] * r[2] - x[11] * r[1]          # omega x r (body)
    w1 = x[11] * r[0] - x[9] * r[2]
    w2 = x[9] * r[1] - x[10] * r[0]
    for j in range(3):
        p_tip[j] = x[j] + R[j, 0] * r[0] + R[j, 1] * r[1] + R[j, 2] * r[2]
        v_tip[j] = x[3 + j] + R[j, 0] * w0 + R[j, 1] * w1 + R[j, 2] * w2
    f = tmp[9, 0:3]
    fn, delta = tip_contact_force(contact, p_tip, v_tip, f)
    tmp[9, 3] = fn
    tmp[9, 4] = delta
    add_point_wrench((f[0], f[1], f[2]), (0.0, 0.0, 0.0), r, R, w)
    for j in range(3):
        tmp[6, j] += f[j]


@njit(cache=True, _nrt=False, inline="always")
def _external_wrench(sched: Schedule, contact: Contact, t: float, x: np.ndarray,
                     trig: tuple[float, float, float, float, float, float], R: np.ndarray,
                     w: np.ndarray, tmp: np.ndarray) -> None:
    """The true external wrench at ``t`` on the state ``x`` with the attitude's
    :func:`euler_trig` ``trig``: ``R`` gets the rotation, ``w`` the CoM wrench (the
    scheduled wrenches and the tool-tip contact), ``tmp`` as in
    :func:`closed_loop_derivative`."""
    rotation_from_trig(trig, R)
    scheduled_wrench(t, sched.rows, sched.table, R, w, tmp[6])
    if contact.enabled != 0 and t < contact.t_off:
        _add_contact(contact, x, R, w, tmp)


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def true_wrench(plant: Plant, t: float, x: np.ndarray, w: np.ndarray, R: np.ndarray,
                tmp: np.ndarray) -> None:
    """The true CoM wrench ``w`` (6: force world, torque body) of ``plant`` at ``t`` on the
    state ``x``: the scheduled wrenches and the tool-tip contact, the same operations as
    :func:`closed_loop_derivative` (which does not depend on the held input for it), without
    the rest of the derivative. ``R`` (3, 3) gets the true rotation; ``tmp`` (>= (10, 6))
    scratch as there. For the loop's ``true`` wrench source; no Python entry point."""
    _external_wrench(plant.sched, plant.contact, t, x, euler_trig(x[6:9]), R, w, tmp)


@njit(cache=True, _nrt=False, inline="always")
def closed_loop_derivative(plant: Plant, t: float, x: np.ndarray, held: Held, w: np.ndarray,
                           out: np.ndarray, R: np.ndarray, tmp: np.ndarray) -> None:
    """``out = d/dt [x, E_in, E_diss, E_abs, Omega, E_act]`` of ``plant`` under the inputs
    ``held``; ``w`` receives the true CoM wrench at ``t``. With the actuator model on, the
    plant input is ``A Omega^2`` of the rotor-speed states and ``held.omega_cmd`` drives the
    motors; otherwise ``held.u`` is applied directly.

    ``R`` (3, 3) and ``tmp`` (>= (10, 6)) are caller-owned scratch (nothing is allocated).
    On return ``tmp[6]`` holds the wrench applied at the tool tip ``[f world, tau world]`` and,
    with contact, ``tmp[9]`` the contact ``[fx, fy, fz, f_n, delta]``."""
    body, mon, rotors = plant.body, plant.mon, plant.rotors
    u, u_o, omega_cmd = held.u, held.u_o, held.omega_cmd
    # the attitude's sines and cosines once, for R, T (the Euler rates) and the actuator port
    trig = euler_trig(x[6:9])
    _external_wrench(plant.sched, plant.contact, t, x, trig, R, w, tmp)
    act = rotors.enabled != 0
    if act:
        # the rotors produce the input from their speeds; the motors track their commands
        ua = tmp[4, 0:4]
        faulted_rotor_wrench(rotors.A, rotors.faults, rotors.n_faults, t, x[15:19], ua)
        plant_derivative_trig(x, trig, ua, w, body, out)
        faulted_motor_derivative(x[15:19], omega_cmd, rotors.tau_up, rotors.tau_down,
                                 rotors.faults, rotors.n_faults, t, out[15:19])
    else:
        plant_derivative_trig(x, trig, u, w, body, out)
        for j in range(15, 19):
            out[j] = 0.0
    q_dot = tmp[5]
    b = tmp[7, :3]
    for j in range(3):
        q_dot[j] = out[j]
        q_dot[3 + j] = out[6 + j]
        b[j] = R[j, 2]
    out[19] = (actuator_port_power_trig(body, mon, trig, u, tmp[4, 0:4], q_dot, b) if act
               else 0.0)
    p_in = port_power(q_dot, b, w, u_o, body.m, mon.m_d, mon.N)
    out[12] = p_in
    out[13] = desired_dissipation_power(b, q_dot, mon.k_bar_T, mon.K_bar_R)
    out[14] = abs(p_in)


@njit(cache=True, _nrt=False)
def actuator_port_power(body: Body, mon: EnergyMonitor, eta: np.ndarray, u: np.ndarray,
                        ua: np.ndarray, q_dot: np.ndarray, b: np.ndarray) -> float:
    """``P_act`` of the module docstring: what the delivered input ``ua`` instead of ``u``
    adds to ``dH_d/dt`` (W), for the vehicle ``body`` (its mass and inverse inertia) at
    attitude ``eta`` moving at ``q_dot`` (``b = R e3``), with the target ``mon``. The plant
    evaluates it on the true state and the delivered input; the energy tank on the state and
    motor model the controller has."""
    return actuator_port_power_trig(body, mon, euler_trig(eta), u, ua, q_dot, b)


@njit(cache=True, _nrt=False)
def actuator_port_power_trig(body: Body, mon: EnergyMonitor,
                             trig: tuple[float, float, float, float, float, float],
                             u: np.ndarray, ua: np.ndarray, q_dot: np.ndarray, b: np.ndarray
                             ) -> float:
    """:func:`actuator_port_power` with the attitude's :func:`euler_trig` given."""
    m, J_inv, m_d, N = body.m, body.J_inv, mon.m_d, mon.N
    dut = ua[0] - u[0]
    # M_qr^-1 du_r, then T of the attitude
    d0, d1, d2 = ua[1] - u[1], ua[2] - u[2], ua[3] - u[3]
    a0 = J_inv[0, 0] * d0 + J_inv[0, 1] * d1 + J_inv[0, 2] * d2
    a1 = J_inv[1, 0] * d0 + J_inv[1, 1] * d1 + J_inv[1, 2] * d2
    a2 = J_inv[2, 0] * d0 + J_inv[2, 1] * d1 + J_inv[2, 2] * d2
    cf, sf, ct, st = trig[0], trig[1], trig[2], trig[3]
    e0 = a0 + sf * st / ct * a1 + cf * st / ct * a2
    e1 = cf * a1 - sf * a2
    e2 = (sf * a1 + cf * a2) / ct
    rot = 0.0
    for j in range(3):
        rot += q_dot[3 + j] * (N[j, 0] * e0 + N[j, 1] * e1 + N[j, 2] * e2)
    bp = b[0] * q_dot[0] + b[1] * q_dot[1] + b[2] * q_dot[2]
    return -(m_d / m) * dut * bp + rot


WORK_ROWS = 17
"""Rows of the (WORK_ROWS, NXS) scratch of :func:`rk4_step` (:data:`FIRST_STAGE_ROW`: the
first stage's wrenches, for the log)."""

FIRST_STAGE_ROW = 16
"""The row of :func:`rk4_step`'s scratch that keeps its first stage's (the derivative at the
step's start) ``[w (6, CoM: f world, tau body), tip wrench (6, world), contact (5: fx, fy,
fz world, f_n, delta; zeros and delta = -inf without contact)]``; the stage's derivative
stays in row 0."""


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def rk4_step(plant: Plant, t: float, dt: float, x: np.ndarray, held: Held, work: np.ndarray,
             R: np.ndarray) -> None:
    """Advance ``x`` in place by one classical RK4 step of length ``dt`` (s) of ``plant``
    under the inputs ``held``.

    ``work`` is a (WORK_ROWS, NXS) scratch (k1..k4, stage state, wrench, derivative scratch,
    the first stage's wrenches: :data:`FIRST_STAGE_ROW`) and ``R`` a (3, 3) scratch; nothing
    is allocated. On return ``work[0]`` and ``work[FIRST_STAGE_ROW]`` hold the derivative and
    the wrenches at the step's start: the loop logs them instead of evaluating the derivative
    once more for the log."""
    k1, k2, k3, k4, xs, w = work[0], work[1], work[2], work[3], work[4], work[5]
    tmp = work[6:16, :6]
    first = work[FIRST_STAGE_ROW]
    tmp[9, :] = 0.0                 # the contact row: none unless the contact writes it
    tmp[9, 4] = -np.inf
    # one call site for the four stages: the derivative is inlined once, not four times (it
    # was most of the loop's compile time)
    for s in range(4):
        c = 0.0 if s == 0 else (0.5 if s < 3 else 1.0)
        if s == 0:
            stage_x = x
        else:
            prev = work[s - 1]
            for j in range(NXS):
                xs[j] = x[j] + c * dt * prev[j]
            stage_x = xs
        closed_loop_derivative(plant, t + c * dt, stage_x, held, w, work[s], R, tmp)
        if s == 0:
            for j in range(6):
                first[j] = w[j]
                first[6 + j] = tmp[6, j]
            for j in range(5):
                first[12 + j] = tmp[9, j]
    for j in range(NXS):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def true_derivative(plant: Plant, t: float, x: np.ndarray, held: Held, w: np.ndarray,
                    out: np.ndarray, R: np.ndarray, tmp: np.ndarray) -> None:
    """:func:`closed_loop_derivative` as a call (arguments as there), for the F/T sensor's
    sample (:func:`aphi.sim.measure.ft_sensor_sample`: the accelerations of a tool with mass);
    the loop's true wrench takes :func:`true_wrench`, the log rows the first RK4 stage's
    (:data:`FIRST_STAGE_ROW`). The RK4 step keeps its own, inlined copy: a call per stage
    copies the records' fields as arguments (hover 22 % slower, ``benchmarks/speed_guard.py``).
    Each inlined copy of the derivative cost some 15 to 30 s of compile
    (``benchmarks/compile_profile.py``). Compiled without a Python entry point (kernels call
    it)."""
    closed_loop_derivative(plant, t, x, held, w, out, R, tmp)
