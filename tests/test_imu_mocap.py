"""IMU readings of a known motion against the analytic specific force and rate plus the
configured noise statistics; bias random walk; motion-capture rate, latency and dropouts."""

import math

import numpy as np
import pytest

from aphi.sensing.imu_mocap import ImuModel, MocapModel
from conftest import rot


def test_imu_matches_specific_force_and_rate_with_configured_noise():
    eta = np.array([0.2, -0.3, 1.0])
    p_dd = np.array([1.0, -2.0, 0.5])
    omega = np.array([0.3, -0.1, 0.7])
    imu = ImuModel(acc_std=0.05, gyro_std=0.003, acc_walk=0.0, gyro_walk=0.0, seed=2)
    x = np.array([imu.measure(eta, p_dd, omega) for _ in range(20000)])
    spec = rot(eta).T @ (p_dd - np.array([0.0, 0.0, 9.81]))
    np.testing.assert_allclose(x[:, :3].mean(axis=0), spec, atol=4 * 0.05 / math.sqrt(20000))
    np.testing.assert_allclose(x[:, 3:].mean(axis=0), omega, atol=4 * 0.003 / math.sqrt(2e4))
    np.testing.assert_allclose(x[:, :3].std(axis=0), 0.05, rtol=0.03)
    np.testing.assert_allclose(x[:, 3:].std(axis=0), 0.003, rtol=0.03)
    hover = ImuModel(acc_std=0.0, gyro_std=0.0, acc_walk=0.0, gyro_walk=0.0)
    np.testing.assert_allclose(hover.measure(np.zeros(3), np.zeros(3), np.zeros(3)),
                               [0, 0, -9.81, 0, 0, 0], atol=1e-15)


@pytest.mark.slow
def test_imu_bias_random_walk_grows_as_sqrt_time():
    walk, dt, n = 1e-3, 1e-3, 4000
    finals = []
    for seed in range(300):
        imu = ImuModel(acc_std=0.0, gyro_std=0.0, acc_walk=walk, gyro_walk=0.0, seed=seed)
        for _ in range(n):
            imu.measure(np.zeros(3), np.zeros(3), np.zeros(3))
        finals.append(imu.bias[:3].copy())
    np.testing.assert_allclose(np.std(finals), walk * math.sqrt(n * dt), rtol=0.08)


def test_mocap_rate_latency_noise_and_dropouts():
    mc = MocapModel(rate_hz=120.0, position_std=1e-3, attitude_std=2e-3, latency_s=0.01,
                    dropout_windows=[(0.5, 0.6)], seed=1)
    got = []
    for k in range(10001):                                  # 1 kHz loop over 10 s
        t = k * 1e-3
        mc.sample(t, np.array([t, 0.0, -1.0]), np.zeros(3))
        for s in mc.deliver(t):
            got.append((t, s))
    times = np.array([s.t_measured for _, s in got])
    assert all(abs(tr - s.t_measured - 0.01) < 1.1e-3 for tr, s in got)   # latency
    assert not np.any((times >= 0.5) & (times < 0.6))                      # dropout window
    assert abs(len(times) - (1200 - 12)) <= 2                              # 120 Hz minus loss
    err = np.array([s.position_world_m - [s.t_measured, 0, -1] for _, s in got])
    # a sample std of n Gaussian values has a relative standard error 1/sqrt(2 n)
    n = err.size
    np.testing.assert_allclose(err.std(), 1e-3, rtol=4.0 / math.sqrt(2 * n))
    with pytest.raises(ValueError, match="dropout_probability"):
        MocapModel(dropout_probability=1.5)
