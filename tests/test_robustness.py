"""Sec. 2.4: the analytic disturbance wrenches equal M_d M^-1 G(eta) (u~ - u) computed from
the controller with and without noise, and the structural claims hold exactly."""

import warnings

import numpy as np
import pytest

from aphi import IdaPbc, load_config
from aphi.config import Remark1Warning
from aphi.control.robustness import (
    closed_loop_torque_noise,
    damping_injection_disturbance,
    energy_shaping_disturbance,
    target_rotational_residual,
    wrench_compensation_disturbance,
)
from aphi.model.port_hamiltonian import desired_inertia_matrix, inertia_matrix, input_matrix
from conftest import newton_euler, random_gains, rot


def _effect(cfg, gains, eta, du):
    """M_d M^-1 G(eta) du: how an input error enters the target dynamics."""
    M = inertia_matrix(cfg.vehicle.m)
    Md = desired_inertia_matrix(gains.m_d, gains.N)
    return Md @ np.linalg.solve(M, input_matrix(eta) @ du)


def _case(rng):
    q = np.r_[rng.normal(size=3), rng.uniform(-1.0, 1.0, 2), rng.uniform(-3, 3)]
    q_dot = rng.normal(size=6)
    w = rng.normal(size=6) * np.r_[3, 3, 3, 0.3, 0.3, 0.3]
    qn = rng.normal(size=6) * np.r_[0.01, 0.01, 0.01, 0.05, 0.05, 0.05]
    qdn = rng.normal(size=6) * 0.1
    wn = rng.normal(size=6) * np.r_[0.5, 0.5, 0.5, 0.05, 0.05, 0.05]
    return q, q_dot, w, q + qn, q_dot + qdn, w + wn


def test_analytic_wrenches_equal_controller_differences():
    cfg = load_config("paper")
    rng = np.random.default_rng(20)
    for _ in range(200):
        gains = random_gains(rng)
        ctrl = IdaPbc(cfg.vehicle, gains)
        q, q_dot, w, qm, qdm, wm = _case(rng)
        eta_star = rng.uniform(-0.3, 0.3, 3)
        true = ctrl.components(q, q_dot, w, eta_star)
        # energy shaping: noise on the attitude only
        es = ctrl.components(np.r_[q[:3], qm[3:]], q_dot, w, eta_star)
        np.testing.assert_allclose(
            energy_shaping_disturbance(qm[3:] - q[3:], gains),
            _effect(cfg, gains, q[3:], es.u_es - true.u_es), atol=1e-9)
        # damping injection: noise on the whole state
        di = ctrl.components(qm, qdm, w, eta_star)
        np.testing.assert_allclose(
            damping_injection_disturbance(q, q_dot, qm, qdm, cfg.vehicle, gains),
            _effect(cfg, gains, q[3:], di.u_di - true.u_di), atol=1e-9)
        # wrench compensation: noise on the attitude and the wrench
        co = ctrl.components(np.r_[q[:3], qm[3:]], q_dot, wm, eta_star)
        np.testing.assert_allclose(
            wrench_compensation_disturbance(q[3:], qm[3:], w, wm, cfg.vehicle, gains),
            _effect(cfg, gains, q[3:], co.u_w - true.u_w), atol=1e-9)


def test_structural_claims_hold_exactly():
    """The paper's structural claims, measured on the controller itself (its components with
    and without noise, through M_d M^-1 G(eta)), not on the closed-form functions: energy
    shaping under attitude noise gives no force; damping injection gives none at
    k_bar_T = 0; wrench compensation gives none at m_d = m; with wrench noise alone the
    force lies along the thrust axis (53)."""
    cfg = load_config("paper")
    rng = np.random.default_rng(21)
    for _ in range(50):
        gains = random_gains(rng)
        q, q_dot, w, qm, qdm, wm = _case(rng)
        eta_star = rng.uniform(-0.3, 0.3, 3)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Remark1Warning)
            g0 = gains.model_copy(update={"k_bar_T": 0.0})
            g1 = gains.model_copy(update={"m_d": cfg.vehicle.m})
        scale = 1e-12 * (1.0 + np.abs(w).max() + np.abs(q_dot).max())
        ctrl = IdaPbc(cfg.vehicle, gains)
        true = ctrl.components(q, q_dot, w, eta_star)
        es = ctrl.components(np.r_[q[:3], qm[3:]], q_dot, w, eta_star)
        f_es = _effect(cfg, gains, q[3:], es.u_es - true.u_es)[:3]
        assert np.abs(f_es).max() <= scale
        c0 = IdaPbc(cfg.vehicle, g0)
        f_di = _effect(cfg, g0, q[3:], c0.components(qm, qdm, w, eta_star).u_di
                       - c0.components(q, q_dot, w, eta_star).u_di)[:3]
        assert np.abs(f_di).max() <= scale
        c1 = IdaPbc(cfg.vehicle, g1)
        f_co = _effect(cfg, g1, q[3:], c1.components(np.r_[q[:3], qm[3:]], q_dot, wm,
                                                     eta_star).u_w
                       - c1.components(q, q_dot, w, eta_star).u_w)[:3]
        assert np.abs(f_co).max() <= scale
        # (53): noise on the wrench only -> the force lies along the thrust axis R e3 (from
        # scipy's rotation, independent of aphi)
        f = _effect(cfg, gains, q[3:], ctrl.components(q, q_dot, wm, eta_star).u_w
                    - true.u_w)[:3]
        b = rot(q[3:]) @ np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(np.cross(f, b), 0.0, atol=1e-12 * (1 + np.abs(f).max()))
        assert np.abs(f).max() > 0.0 or gains.m_d == cfg.vehicle.m


def _T(eta):
    """eta_dot = T(eta) omega, from the notes (written out, independent of aphi)."""
    f, t = eta[0], eta[1]
    return np.array([[1, np.sin(f) * np.tan(t), np.cos(f) * np.tan(t)],
                     [0, np.cos(f), -np.sin(f)],
                     [0, np.sin(f) / np.cos(t), np.cos(f) / np.cos(t)]])


def test_closed_loop_torque_noise_is_not_the_printed_one():
    """A noisy measured torque tau~ = tau + tau_N fed to IDA-PBC and the pre-compensation,
    applied to the physical plant (Newton-Euler, conftest): N eta_dd differs from the target
    dynamics (28) by exactly (I - N T M_qr^-1) tau_N, not by the printed (I - N) tau_N; at
    N = M_qr (hover) the noise has no effect at all."""
    cfg = load_config("paper")
    rng = np.random.default_rng(23)
    m, g, J = cfg.vehicle.m, cfg.vehicle.g, np.asarray(cfg.vehicle.M_qr)
    ratios = []
    for _ in range(100):
        gains = random_gains(rng)
        ctrl = IdaPbc(cfg.vehicle, gains)
        q, q_dot, w, _, _, _ = _case(rng)
        eta, eta_d = q[3:], q_dot[3:]
        tau_n = rng.normal(size=3) * 0.05
        wm = np.r_[w[:3], w[3:] + tau_n]
        eta_star = rng.uniform(-0.3, 0.3, 3)
        u_o = np.r_[rng.uniform(10, 20), rng.normal(size=3) * 0.1]
        u = ctrl.input(q, q_dot, wm, eta_star, u_o)
        T = _T(eta)
        omega = np.linalg.solve(T, eta_d)
        _, w_dot = newton_euler(u, w, rot(eta), omega, m, g, J)
        h = 1e-6                                 # Tdot along eta_dot, central difference
        Td = (_T(eta + h * eta_d) - _T(eta - h * eta_d)) / (2 * h)
        eta_dd = Td @ omega + T @ w_dot
        N = np.asarray(gains.N)
        resid = (N @ eta_dd + np.asarray(gains.K_p) @ (eta - eta_star)
                 + np.asarray(gains.K_bar_R) @ eta_d - w[3:] - N @ u_o[1:])
        closed = closed_loop_torque_noise(eta, tau_n, cfg.vehicle, gains)
        np.testing.assert_allclose(resid, closed, atol=1e-6 * np.abs(tau_n).max())
        np.testing.assert_allclose(closed, tau_n - N @ T @ np.linalg.solve(J, tau_n),
                                   rtol=1e-12, atol=1e-15)
        # the package's residual of (28) on its own plant kernel agrees
        x = np.r_[q[:3], q_dot[:3], eta, omega]
        np.testing.assert_allclose(
            target_rotational_residual(x, u, w, eta_star, u_o, cfg.vehicle, gains), resid,
            atol=1e-6 * np.abs(tau_n).max())
        printed = (np.eye(3) - N) @ tau_n
        ratios.append(np.linalg.norm(closed) / np.linalg.norm(printed))
    assert min(ratios) < 0.5 and max(ratios) > 1.5     # the printed form is not the effect
    # at hover with N = M_qr (roll, pitch; yaw kept) the noise does not reach the rotation
    gains = cfg.idapbc.model_copy(update={"N": np.diag(np.diag(J))})
    closed = closed_loop_torque_noise(np.zeros(3), np.array([0.05, -0.03, 0.02]),
                                      cfg.vehicle, gains)
    np.testing.assert_allclose(closed, 0.0, atol=1e-15)
    # with the paper's small N = 0.008 the closed-loop pitch effect is about half the printed
    g8 = cfg.idapbc.model_copy(update={"N": np.diag([0.008, 0.008, 0.0274])})
    c8 = closed_loop_torque_noise(np.zeros(3), np.array([0.0, 1.0, 0.0]), cfg.vehicle, g8)
    assert c8[1] == pytest.approx(1 - 0.008 / J[1, 1], rel=1e-12)
    assert 0.45 < c8[1] / (1 - 0.008) < 0.55
