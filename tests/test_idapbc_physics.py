"""IDA-PBC applied to the physical plant equals the target dynamics (notes, eq. 28).

The plant and the target are written out here with numpy/scipy; aphi provides only the
controller under test (and T, Tdot, which test_frames checks against scipy)."""

import numpy as np
import pytest

from aphi import IdaPbc, SingularAttitudeError, load_config
from aphi.model.frames import euler_rate_matrix, euler_rate_matrix_dot
from aphi.model.plant import plant_derivative
from aphi.model.port_hamiltonian import (
    desired_dissipation_matrix,
    desired_inertia_matrix,
    dissipation_matrix,
    inertia_matrix,
    input_matrix,
    input_matrix_pinv,
)
from conftest import newton_euler, random_gains, random_spd, rot

E3 = np.array([0.0, 0.0, 1.0])


def _random_case(rng, cfg):
    cfg.vehicle.m = float(rng.uniform(0.5, 3.0))
    cfg.vehicle.M_qr = random_spd(rng, 0.005, 0.05)
    gains = random_gains(rng)
    q = np.r_[rng.normal(size=3), rng.uniform(-1.3, 1.3, 2), rng.uniform(-3, 3)]
    q_dot = rng.normal(size=6) * np.r_[1, 1, 1, 2, 2, 2]
    w = rng.normal(size=6) * np.r_[5, 5, 5, 0.5, 0.5, 0.5]
    eta_star = rng.uniform(-0.5, 0.5, 3)
    u_o = np.r_[rng.uniform(0, 30), rng.normal(size=3)]
    return gains, q, q_dot, w, eta_star, u_o


def _accelerations(cfg, u, q, q_dot, w):
    """Physical accelerations in (p, eta) coordinates from Newton-Euler."""
    eta, eta_dot = q[3:], q_dot[3:]
    T = np.empty((3, 3))
    Td = np.empty((3, 3))
    euler_rate_matrix(eta, T)
    euler_rate_matrix_dot(eta, eta_dot, Td)
    omega = np.linalg.solve(T, eta_dot)
    p_dd, w_dot = newton_euler(u, w, rot(eta), omega, cfg.vehicle.m, cfg.vehicle.g,
                               cfg.vehicle.M_qr)
    return p_dd, T @ w_dot + Td @ omega


def test_closed_loop_equals_target_dynamics_random():
    rng = np.random.default_rng(10)
    cfg = load_config("paper")
    worst = 0.0
    for _ in range(300):
        gains, q, q_dot, w, eta_star, u_o = _random_case(rng, cfg)
        ctrl = IdaPbc(cfg.vehicle, gains)
        u = ctrl.input(q, q_dot, w, eta_star, u_o)
        p_dd, eta_dd = _accelerations(cfg, u, q, q_dot, w)
        m, g, md = cfg.vehicle.m, cfg.vehicle.g, gains.m_d
        Rm = rot(q[3:])
        P = Rm @ np.outer(E3, E3) @ Rm.T
        rot_target = (-gains.K_p @ (q[3:] - eta_star) - gains.K_bar_R @ q_dot[3:] + w[3:]
                      + gains.N @ u_o[1:])
        trans_target = (md * g * E3 - gains.k_bar_T * P @ q_dot[:3] + P @ w[:3]
                        + (md / m) * (np.eye(3) - P) @ w[:3] - (md / m) * Rm @ E3 * u_o[0])
        err_r = np.abs(gains.N @ eta_dd - rot_target).max() / (1 + np.abs(rot_target).max())
        err_t = np.abs(md * p_dd - trans_target).max() / (1 + np.abs(trans_target).max())
        worst = max(worst, err_r, err_t)
    assert worst < 1e-10, worst


def test_components_closed_forms_of_notes(paper):
    """Each component of (29), computed from the PH operators, has the notes' closed form."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        gains, q, q_dot, w, eta_star, u_o = _random_case(rng, paper)
        c = IdaPbc(paper.vehicle, gains).components(q, q_dot, w, eta_star, u_o)
        m, md = paper.vehicle.m, gains.m_d
        b = rot(q[3:]) @ E3
        Ni = np.linalg.inv(gains.N)
        np.testing.assert_allclose(c.u_es, np.r_[0.0, -Ni @ gains.K_p @ (q[3:] - eta_star)],
                                   atol=1e-10)
        kT = (m / md) ** 2 * gains.k_bar_T
        KR = Ni @ (gains.K_bar_R - gains.k_d * gains.N) @ Ni
        np.testing.assert_allclose(
            c.u_di, np.r_[kT * (md / m) * b @ q_dot[:3], -KR @ gains.N @ q_dot[3:]], atol=1e-9)
        np.testing.assert_allclose(
            c.u_w, np.r_[-(m / md - 1) * b @ w[:3], (Ni - np.eye(3)) @ w[3:]], atol=1e-9)
        np.testing.assert_allclose(c.u_i, c.u_es + c.u_di + c.u_w + c.u_o, atol=1e-12)
        assert c["u_es"] is c.u_es


def test_plant_kernel_matches_newton_euler(paper):
    rng = np.random.default_rng(12)
    J = paper.vehicle.M_qr
    for _ in range(50):
        x = np.r_[rng.normal(size=6), rng.uniform(-1.3, 1.3, 3), rng.normal(size=3)]
        u = np.r_[rng.uniform(0, 30), rng.normal(size=3)]
        w = rng.normal(size=6)
        out = np.empty(12)
        plant_derivative(x, u, w, paper.vehicle.m, paper.vehicle.g, J, np.linalg.inv(J), out)
        p_dd, w_dot = newton_euler(u, w, rot(x[6:9]), x[9:], paper.vehicle.m, paper.vehicle.g, J)
        np.testing.assert_allclose(out[3:6], p_dd, atol=1e-12)
        np.testing.assert_allclose(out[9:], w_dot, atol=1e-10)
        T = np.empty((3, 3))
        euler_rate_matrix(x[6:9], T)
        np.testing.assert_allclose(out[6:9], T @ x[9:], atol=1e-12)


def test_ph_structure_and_matching_condition():
    """G+ G = I; the left annihilator of G kills the matching residual (5); Remark 1 R_d."""
    rng = np.random.default_rng(13)
    cfg = load_config("paper")
    for _ in range(100):
        gains = random_gains(rng)
        eta = np.r_[rng.uniform(-1.3, 1.3, 2), rng.uniform(-3, 3)]
        G = input_matrix(eta)
        Gp = input_matrix_pinv(eta)
        np.testing.assert_allclose(Gp @ G, np.eye(4), atol=1e-14)
        np.testing.assert_allclose(Gp, np.linalg.pinv(G), atol=1e-12)
        # matching (5) for the energy-shaping choice (21): the part of
        # dH/dq - M M_d^-1 dH_d/dq outside range(G) vanishes.
        m, g = cfg.vehicle.m, cfg.vehicle.g
        M = inertia_matrix(m)
        Md = desired_inertia_matrix(gains.m_d, gains.N)
        np.testing.assert_allclose(M, np.diag([m, m, m, 1, 1, 1]), atol=0)
        eta_e = rng.normal(size=3)
        dH = np.r_[0, 0, -m * g, 0, 0, 0]
        dHd = np.r_[0, 0, -gains.m_d * g, gains.K_p @ eta_e]
        resid = dH - M @ np.linalg.solve(Md, dHd)
        G_perp = np.linalg.svd(G.T)[2][4:]          # rows span the left null space of G
        np.testing.assert_allclose(G_perp @ G, 0, atol=1e-12)
        np.testing.assert_allclose(G_perp @ resid, 0, atol=1e-9)
        # Remark 1: the damped closed loop has R_d = M_d M^-1 (R + G K_v G^T M^-1 M_d) = R_d
        kT = gains.k_T(m)
        Kv = np.zeros((4, 4))
        Kv[0, 0] = kT
        Kv[1:, 1:] = gains.K_R
        Rd = Md @ np.linalg.inv(M) @ (dissipation_matrix(gains.k_d)
                                       + G @ Kv @ G.T @ np.linalg.inv(M) @ Md)
        expected = desired_dissipation_matrix(eta, gains.k_bar_T, gains.K_bar_R)
        np.testing.assert_allclose(Rd, expected, atol=1e-9 * np.abs(expected).max())
        b = rot(eta) @ E3
        np.testing.assert_allclose(expected[:3, :3], gains.k_bar_T * np.outer(b, b), atol=1e-12)
        assert np.linalg.eigvalsh(expected[:3, :3]).min() > -1e-12   # PSD in translation


def test_bad_inputs_are_refused(paper):
    ctrl = IdaPbc(paper.vehicle, paper.idapbc)
    z6, z3, z4 = np.zeros(6), np.zeros(3), np.zeros(4)
    with pytest.raises(SingularAttitudeError):
        ctrl.input(np.r_[0, 0, 0, 0, np.pi / 2, 0], z6, z6, z3, z4)
    with pytest.raises(ValueError, match="q_dot contains a non-finite"):
        ctrl.input(z6, np.r_[np.nan, 0, 0, 0, 0, 0], z6, z3, z4)
    with pytest.raises(ValueError, match=r"w_ext must have shape \(6,\)"):
        ctrl.input(z6, z6, z3, z3, z4)


def test_port_power_is_the_composed_operators(paper):
    """The closed form of the port power of Proposition 2 (the compiled loop's) equals
    q_dot^T M_d M^-1 (w + G (u_w(w) + u_o)) built from the port-Hamiltonian operators."""
    from aphi.control.idapbc import controller_record, port_power, wrench_compensation_input
    from aphi.model.port_hamiltonian import desired_inertia_matrix, inertia_matrix, input_matrix

    rng = np.random.default_rng(31)
    for _ in range(100):
        gains = random_gains(rng)
        eta = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-3, 3)]
        b = input_matrix(eta)[:3, 0] * -1.0
        q_dot, w = rng.normal(size=6), rng.normal(size=6) * 3
        u_o = np.r_[rng.uniform(5, 20), rng.normal(size=3)]
        m = paper.vehicle.m
        uw = np.empty(4)
        wrench_compensation_input(controller_record(paper.vehicle, gains), w, b, uw,
                                  np.empty((2, 6)))
        G = input_matrix(eta)
        ref = q_dot @ desired_inertia_matrix(gains.m_d, gains.N) @ np.linalg.solve(
            inertia_matrix(m), w + G @ (uw + u_o))
        got = port_power(q_dot, b, w, u_o, m, gains.m_d, np.asarray(gains.N))
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_three_by_three_kernels_match_numpy():
    from aphi._kernels import inv3, sym_eig3

    rng = np.random.default_rng(32)
    for _ in range(200):
        A = rng.normal(size=(3, 3)) + 3 * np.eye(3)
        out = np.empty((3, 3))
        inv3(A, out)
        np.testing.assert_allclose(out, np.linalg.inv(A), rtol=1e-10, atol=1e-12)
        S = A + A.T
        lam, V, W = np.empty(3), np.empty((3, 3)), np.empty((3, 3))
        sym_eig3(S, lam, V, W)
        np.testing.assert_allclose(V @ np.diag(lam) @ V.T, S, atol=1e-12 * np.abs(S).max())
        np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-13)
        np.testing.assert_allclose(np.sort(lam), np.linalg.eigvalsh(S), rtol=1e-12,
                                   atol=1e-12)
    lam, V, W = np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    sym_eig3(np.diag([3.0, 1.0, 2.0]), lam, V, W)              # already diagonal
    np.testing.assert_array_equal(lam, [3.0, 1.0, 2.0])
