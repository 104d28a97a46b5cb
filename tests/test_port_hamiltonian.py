"""Proposition 1 of the paper on the physical plant: after the pre-compensation (8) the
quadrotor is the port-Hamiltonian system (10) with the energy (11), cyclo-passive with
``dH/dt = -k_d |eta_dot|^2 + q_dot^T (G u_i + w_ext)``.

The plant is integrated here from Newton-Euler (conftest, scipy's rotation); aphi provides the
pre-compensation under test, the energy ``H`` of (11) and ``T(eta)`` (which test_frames checks
against scipy). The balance is checked along a tumbling, pushed flight with time-varying
inputs, to the integrator's accuracy."""

import numpy as np
from scipy.integrate import solve_ivp

from aphi.control.precompensation import precompensation
from aphi.model.frames import euler_rate_matrix
from aphi.model.plant import Body
from aphi.model.port_hamiltonian import hamiltonian
from conftest import newton_euler, random_spd, rot

E3 = np.array([0.0, 0.0, 1.0])


def test_pre_compensated_plant_is_cyclo_passive_with_the_energy_of_eq_11():
    rng = np.random.default_rng(11)
    m, g, k_d = 1.3, 9.81, 1.7
    J = random_spd(rng, 0.01, 0.04)
    J_inv = np.linalg.inv(J)
    body = Body(m, g, J, J_inv)
    w_ext = np.r_[rng.normal(size=3) * 2.0, rng.normal(size=3) * 0.1]   # world f, body tau
    a, f = rng.normal(size=(4, 3)), rng.uniform(0.5, 3.0, (4, 3))

    def inputs(t):
        s = (a * np.sin(f * t)).sum(axis=1)
        return 14.0 + 3.0 * s[0], 0.8 * s[1:]              # u_t (N), u_r_bar (rad/s^2)

    tmp, u_r = np.empty((12, 6)), np.empty(3)
    T = np.empty((3, 3))

    def rhs(t, x):
        eta, omega = x[6:9], x[9:12]
        euler_rate_matrix(eta, T)
        eta_dot = T @ omega
        u_t, u_r_bar = inputs(t)
        precompensation(body, k_d, eta, eta_dot, u_r_bar, w_ext[3:], u_r, tmp)
        p_dd, w_dot = newton_euler(np.r_[u_t, u_r], w_ext, rot(eta), omega, m, g, J)
        return np.r_[x[3:6], p_dd, eta_dot, w_dot]

    def supply(t, x):
        """-k_d |eta_dot|^2 + q_dot^T (G u_i + w_ext), with G = diag(-R e3, I) of (12)."""
        eta, omega = x[6:9], x[9:12]
        euler_rate_matrix(eta, T)
        eta_dot = T @ omega
        u_t, u_r_bar = inputs(t)
        force = -u_t * rot(eta) @ E3 + w_ext[:3]
        return -k_d * eta_dot @ eta_dot + x[3:6] @ force + eta_dot @ (u_r_bar + w_ext[3:])

    def energy(x):
        euler_rate_matrix(x[6:9], T)
        q = np.r_[x[0:3], x[6:9]]
        p = np.r_[m * x[3:6], T @ x[9:12]]                  # p = M q_dot, M = diag(m I, I)
        return hamiltonian(q, p, m, g)

    x0 = np.r_[0.0, 0.0, -1.0, 0.5, -0.3, 0.2, 0.3, -0.4, 1.0, 0.8, -0.6, 0.5]
    t_end = 3.0
    sol = solve_ivp(lambda t, z: np.r_[rhs(t, z[:12]), supply(t, z[:12])], (0.0, t_end),
                    np.r_[x0, 0.0], rtol=1e-11, atol=1e-12, dense_output=True)
    assert sol.success
    for t in np.linspace(0.5, t_end, 6):
        z = sol.sol(t)
        dH = energy(z[:12]) - energy(x0)
        assert abs(dH - z[12]) < 1e-6 * (1.0 + abs(z[12])), (t, dH, z[12])
    # the flight is not trivial: it tumbles and exchanges energy with the inputs
    assert np.ptp(sol.y[6:9], axis=1).max() > 0.3 and abs(sol.y[12, -1]) > 1.0
