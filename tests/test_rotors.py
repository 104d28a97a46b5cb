"""Rotor allocation and motor dynamics: the map from physics (r x F, drag torque), exact round
trips within limits, the saturation priority, the first-order step response, and hover."""

import math

import numpy as np
import pytest

from aphi import load_config
from aphi.model.rotors import (
    SAT_RP,
    SAT_THRUST,
    SAT_YAW,
    allocate,
    allocation_matrix,
    motor_derivative,
    rotor_wrench,
)
from aphi.sim import Scenario, simulate

CF, CT, D = 1e-5, 1.6e-7, 0.25


@pytest.mark.parametrize("spin_first", [1, -1])
@pytest.mark.parametrize("layout,angles", [("plus", [0, 90, 180, 270]),
                                           ("x", [45, 135, 225, 315])])
def test_allocation_matrix_is_rigid_body_mechanics(layout, angles, spin_first):
    """Each rotor i at r_i (body, NED) pushes f_i = c_f Omega_i^2 along -z_B and spins with
    angular velocity w_i = -s_i Omega_i e3 (s_i = +1: counter-clockwise seen from above, the
    rotation vector points up). Air drag acts on the rotor against its spin,
    -c_t Omega_i^2 w_i / |w_i|; the motor holds the rotor against it, so the body receives
    that drag torque. Rotor 0 turns with s_0 = spin_first and the spins alternate."""
    A = allocation_matrix(layout, D, CF, CT, spin_first)
    omega = np.array([500.0, 620.0, 580.0, 700.0])
    u = np.empty(4)
    rotor_wrench(A, omega, u)
    e3 = np.array([0.0, 0.0, 1.0])
    thrust, torque = 0.0, np.zeros(3)
    for i, a in enumerate(np.deg2rad(angles)):
        r = D * np.array([math.cos(a), math.sin(a), 0.0])
        f = CF * omega[i] ** 2
        s_i = spin_first * (-1) ** i
        w_rotor = -s_i * omega[i] * e3
        drag_on_rotor = -CT * omega[i] ** 2 * w_rotor / np.linalg.norm(w_rotor)
        thrust += f
        torque += np.cross(r, -f * e3) + drag_on_rotor
    np.testing.assert_allclose(u, np.r_[thrust, torque], rtol=1e-12)
    # spin_first = 1: the first rotor turns counter-clockwise seen from above, so its drag
    # yaws the body clockwise seen from above, which is +z_B in NED
    yaw_first = A[3, 0] * omega[0] ** 2
    assert np.sign(yaw_first) == spin_first


def test_allocation_round_trips_within_limits():
    rng = np.random.default_rng(3)
    for layout in ("plus", "x"):
        A = allocation_matrix(layout, D, CF, CT)
        Ai = np.linalg.inv(A)
        for _ in range(200):
            omega = rng.uniform(300, 900, 4)
            u = np.empty(4)
            rotor_wrench(A, omega, u)
            cmd = np.empty(4)
            assert allocate(Ai, u, 100.0**2, 1000.0**2, cmd, np.empty((3, 4))) == 0
            np.testing.assert_allclose(cmd, omega, rtol=1e-12)


def test_saturation_keeps_thrust_then_roll_pitch_before_yaw():
    A = allocation_matrix("plus", D, CF, CT)
    Ai = np.linalg.inv(A)
    lo, hi = 100.0**2, 1000.0**2
    u = np.array([14.6, 0.3, -0.2, 2.0])                     # yaw far beyond authority
    cmd = np.empty(4)
    flag = allocate(Ai, u, lo, hi, cmd, np.empty((3, 4)))
    got = np.empty(4)
    rotor_wrench(A, cmd, got)
    assert flag == SAT_YAW
    np.testing.assert_allclose(got[:3], u[:3], rtol=1e-9)    # thrust, roll, pitch exact
    assert 0 < got[3] < u[3]                                 # yaw reduced, same sign
    assert np.all(cmd**2 <= hi * (1 + 1e-12)) and np.all(cmd**2 >= lo * (1 - 1e-12))
    u = np.array([14.6, 20.0, 0.0, 0.5])                     # roll beyond authority too
    flag = allocate(Ai, u, lo, hi, cmd, np.empty((3, 4)))
    rotor_wrench(A, cmd, got)
    assert flag & SAT_RP and not flag & SAT_THRUST
    np.testing.assert_allclose(got[0], u[0], rtol=1e-9)      # thrust kept
    assert 0 < got[1] < u[1]
    assert allocate(Ai, np.array([100.0, 0, 0, 0]), lo, hi, cmd, np.empty((3, 4))) & SAT_THRUST


@pytest.mark.parametrize("tau_up,tau_down", [(0.03, 0.03), (0.0125, 0.025)])
def test_motor_lag_matches_first_order_step_response(tau_up, tau_down):
    """Each rotor follows exp(-t / tau) towards its command, with the spin-up constant when
    it speeds up and the spin-down one when it slows down (RotorS-like 12.5 / 25 ms)."""
    h = 1e-4
    w = np.full(4, 600.0)
    cmd = np.array([700.0, 500.0, 650.0, 600.0])
    d = np.empty(4)
    for _ in range(int(0.05 / h)):                           # RK4 on the kernel
        k = []
        for c in (0.0, 0.5, 0.5, 1.0):
            y = w + c * h * (k[-1] if k else 0.0)
            motor_derivative(y, cmd, tau_up, tau_down, d)
            k.append(d.copy())
        w = w + h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
    tau = np.where(cmd >= 600.0, tau_up, tau_down)
    np.testing.assert_allclose(w, cmd + (600.0 - cmd) * np.exp(-0.05 / tau), rtol=1e-10)


def test_hover_with_actuators_is_an_equilibrium():
    cfg = load_config("paper", ["vehicle.rotors.enabled=true"])
    log = simulate(cfg, Scenario.hover(cfg, 2.0))
    np.testing.assert_allclose(log["p"], log["p_d"], atol=1e-9)
    hover = math.sqrt(cfg.vehicle.m * cfg.vehicle.g / (4 * cfg.vehicle.rotors.c_f))
    np.testing.assert_allclose(log["rotor_speed"], hover, rtol=1e-9)
    np.testing.assert_allclose(log["u_actual"], log["u"], atol=1e-9)
    assert log["saturation"].max() == 0
