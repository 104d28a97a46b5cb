"""Attitude kinematics against scipy and finite differences (independent references)."""

import numpy as np
import pytest

from aphi.model.frames import (
    SingularAttitudeError,
    check_attitude,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    rotation_zyx,
)
from conftest import rot


def _R(eta):
    out = np.empty((3, 3))
    rotation_zyx(np.asarray(eta, float), out)
    return out


def _T(eta):
    out = np.empty((3, 3))
    euler_rate_matrix(np.asarray(eta, float), out)
    return out


def test_rotation_matches_scipy_zyx():
    rng = np.random.default_rng(1)
    for _ in range(200):
        eta = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        np.testing.assert_allclose(_R(eta), rot(eta), atol=1e-14)


def test_T_maps_body_rate_to_euler_rates():
    """omega from R^T dR/dt (central differences of scipy rotations) equals T^-1 eta_dot."""
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(100):
        eta = rng.uniform([-1.4, -1.4, -3], [1.4, 1.4, 3])
        eta_dot = rng.normal(size=3)
        Rdot = (rot(eta + h * eta_dot) - rot(eta - h * eta_dot)) / (2 * h)
        W = rot(eta).T @ Rdot
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(_T(eta) @ omega, eta_dot, atol=1e-7)
        Ti = np.empty((3, 3))
        euler_rate_matrix_inv(eta, Ti)
        np.testing.assert_allclose(Ti @ _T(eta), np.eye(3), atol=1e-12)


def test_T_dot_matches_finite_difference():
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(100):
        eta = rng.uniform([-1.4, -1.4, -3], [1.4, 1.4, 3])
        eta_dot = rng.normal(size=3)
        Td = np.empty((3, 3))
        euler_rate_matrix_dot(eta, eta_dot, Td)
        fd = (_T(eta + h * eta_dot) - _T(eta - h * eta_dot)) / (2 * h)
        np.testing.assert_allclose(Td, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("theta", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-5, np.nan])
def test_singular_attitude_is_refused(theta):
    with pytest.raises(SingularAttitudeError, match="singularity"):
        check_attitude(np.array([0.1, theta, 0.0]))
