"""Sec. 2.4: the analytic disturbance wrenches equal M_d M^-1 G(eta) (u~ - u) computed from
the controller with and without noise, and the structural claims hold exactly."""

import warnings

import numpy as np

from aphi import IdaPbc, load_config
from aphi.config import Remark1Warning
from aphi.control.robustness import (
    damping_injection_disturbance,
    energy_shaping_disturbance,
    wrench_compensation_disturbance,
)
from aphi.model.port_hamiltonian import desired_inertia_matrix, inertia_matrix, input_matrix
from conftest import random_gains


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
    cfg = load_config("paper")
    rng = np.random.default_rng(21)
    for _ in range(50):
        gains = random_gains(rng)
        q, q_dot, w, qm, qdm, wm = _case(rng)
        assert np.all(energy_shaping_disturbance(qm[3:] - q[3:], gains)[:3] == 0.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Remark1Warning)
            g0 = gains.model_copy(update={"k_bar_T": 0.0})
            g1 = gains.model_copy(update={"m_d": cfg.vehicle.m})
        assert np.all(damping_injection_disturbance(q, q_dot, qm, qdm, cfg.vehicle,
                                                    g0)[:3] == 0.0)
        assert np.all(wrench_compensation_disturbance(q[3:], qm[3:], w, wm, cfg.vehicle,
                                                      g1)[:3] == 0.0)
        # (53): noise on the wrench only -> the force lies along the thrust axis
        f = wrench_compensation_disturbance(q[3:], q[3:], w, wm, cfg.vehicle, gains)[:3]
        b = np.linalg.svd(input_matrix(q[3:])[:3, :1])[0][:, 0]
        np.testing.assert_allclose(np.cross(f, b), 0.0, atol=1e-12)
