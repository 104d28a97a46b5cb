"""The state estimator: quaternion kernels, the UKF against the exact linear Kalman filter,
exact delayed-measurement handling, Monte Carlo consistency (NEES inside chi-square bounds),
convergence from a wrong initial state, motion-capture dropouts, and the closed loop on the
estimated state."""


import numpy as np
import pytest
import scipy.stats as st
from scipy.linalg import expm

from aphi import load_config
from aphi.model.frames import (
    euler_from_quat,
    quat_conj_mul,
    quat_exp,
    quat_from_euler,
    quat_log,
    quat_mul,
    quat_rotation,
    rotation_zyx,
)
from aphi.sensing.imu_mocap import Imu, imu_measure, mocap_measure
from aphi.sensing.noise import seed_streams
from aphi.sensing.ukf import UKF_WS_ROWS, UkfBuffers, UkfParams, ukf_step, ukf_weights
from aphi.sim import Scenario, simulate
from aphi.sim.simulator import simulate_batch

DT, G = 1e-3, 9.81


def hat(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
ACC, GYRO, POS, ATT = 0.05, 0.003, 5e-4, 2e-3
STD0 = np.repeat([0.01, 0.05, 0.02, 0.1, 0.005], 3)


def test_quaternion_kernels_agree_with_rotation_matrices():
    rng = np.random.default_rng(0)
    q, dq, qd = np.empty(4), np.empty(4), np.empty(4)
    R, Rq, Rd = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    e, d2 = np.empty(3), np.empty(3)
    for _ in range(200):
        eta = rng.uniform([-3.0, -1.5, -3.0], [3.0, 1.5, 3.0])
        quat_from_euler(eta, q)
        rotation_zyx(eta, R)
        quat_rotation(q, Rq)
        np.testing.assert_allclose(Rq, R, atol=1e-12)
        euler_from_quat(q, e)
        np.testing.assert_allclose(e, eta, atol=1e-8)
        # q Exp(d) is the body-frame perturbation R expm(hat d)
        d = rng.normal(size=3) * rng.uniform(0.0, 1.0)
        quat_exp(d, dq)
        quat_mul(q, dq, qd)
        quat_rotation(qd, Rd)
        np.testing.assert_allclose(Rd, R @ expm(hat(d)), atol=1e-12)
        quat_log(dq, d2)
        np.testing.assert_allclose(d2, d, atol=1e-12)
    quat_log(-dq, d2)                                    # both signs of q
    np.testing.assert_allclose(d2, d, atol=1e-12)
    # q^-1 (q Exp(d)) = Exp(d): the relative rotation the filter's residuals use
    rel = np.empty(4)
    quat_conj_mul(q, qd, rel)
    np.testing.assert_allclose(rel, dq, atol=1e-12)


def _buffers(latency, x0):
    B = latency + 2
    bx, bP = np.zeros((B, 16)), np.zeros((B, 15, 15))
    bx[0] = x0
    bP[0] = np.diag(STD0 ** 2)
    return bx, bP, np.zeros((B, 6)), np.zeros((B, 8))


def _q_noise(aw=0.0, gw=0.0):
    return np.repeat([(0.5 * ACC * DT * DT) ** 2, (ACC * DT) ** 2, (GYRO * DT) ** 2,
                      aw * aw * DT, gw * gw * DT], 3)


def _static_data(seed, n, bias):
    """IMU and motion-capture data of a vehicle at rest, level, at p = (0, 0, -1)."""
    rng = seed_streams(seed)
    R, q = np.eye(3), np.array([1.0, 0, 0, 0])
    p = np.array([0.0, 0.0, -1.0])
    imu, meas, tmp = np.empty((n, 6)), np.zeros((n, 8)), np.empty(7)
    b = np.array(bias, dtype=float)
    nxt = 0.0
    for k in range(n):
        imu_measure(Imu(ACC, GYRO, 0.0, 0.0, G, DT), R, np.zeros(3), np.zeros(3), b, rng,
                    imu[k])
        if k * DT >= nxt - 1e-12:
            nxt += 1.0 / 120.0
            mocap_measure(p, q, POS, ATT, rng, tmp, meas[k])
            meas[k, 7] = 1.0
    return imu, meas


def _run_filter(imu, meas, latency, x0, upto):
    bx, bP, bimu, bmeas = _buffers(latency, x0)
    B = bx.shape[0]
    w, ws = ukf_weights(1.0, 2.0, 0.0), np.zeros((UKF_WS_ROWS, 16))
    r = np.repeat([POS, ATT], 3)
    out = []
    for k in range(upto):
        bmeas[k % B] = meas[k]
        nis = ukf_step(UkfParams(_q_noise(), r, w, G, DT), UkfBuffers(bx, bP, bimu, bmeas), k,
                       latency, imu[k], ws)
        assert nis != -1.0
        out.append((bx[k % B].copy(), bP[k % B].copy()))
    return out


def test_ukf_equals_the_linear_kalman_filter_on_the_vertical_axis():
    """At rest and level, the vertical channel [p_z, v_z, b_az] is linear and decoupled up to
    second order in the tilt estimate (~1e-3 rad here): the unscented filter gives the Kalman
    filter's estimate to 0.1 % of its standard deviation and its covariance to 0.1 %."""
    n = 3000
    imu, meas = _static_data(3, n, [0.05, -0.03, 0.08, 0.0, 0.0, 0.0])
    x0 = np.zeros(16)
    x0[2], x0[6] = -1.0, 1.0
    xe, Pe = _run_filter(imu, meas, 0, x0, n)[-1]
    F = np.array([[1.0, DT, -0.5 * DT * DT], [0.0, 1.0, -DT], [0.0, 0.0, 1.0]])
    Qz = np.diag([(0.5 * DT * DT * ACC) ** 2, (ACC * DT) ** 2, 0.0])
    x, P = np.array([-1.0, 0.0, 0.0]), np.diag(STD0[[2, 5, 11]] ** 2)
    for k in range(n):
        if k > 0:
            u = imu[k, 2] + G                              # the sample ending the step
            x = F @ x + np.array([0.5 * DT * DT * u, DT * u, 0.0])
            P = F @ P @ F.T + Qz
        if meas[k, 7]:
            S = P[0, 0] + POS ** 2
            K = P[:, 0] / S
            x = x + K * (meas[k, 2] - x[0])
            P = P - np.outer(K, K) * S
    sigma = np.sqrt(np.diag(P))
    assert np.all(np.abs(np.array([xe[2], xe[5], xe[12]]) - x) < 1e-3 * sigma)
    np.testing.assert_allclose(Pe[np.ix_([2, 5, 11], [2, 5, 11])], P, rtol=1e-3)


def test_delayed_pose_gives_exactly_the_on_time_filter():
    """With the latency handled by re-propagation, once the delayed filter has received the
    same poses as a filter that got them on time, the two estimates are identical."""
    n, lat = 600, 5
    imu, meas = _static_data(4, n, [0.05, -0.03, 0.08, 0.002, -0.001, 0.0015])
    x0 = np.zeros(16)
    x0[2], x0[6] = -1.0, 1.0
    on_time = _run_filter(imu, meas, 0, x0, n)
    late = _run_filter(imu, meas, lat, x0, n)
    captured = np.flatnonzero(meas[:, 7])
    checked = 0
    for k in range(lat, n):
        if not np.any((captured > k - lat) & (captured <= k)):   # both have the same poses
            np.testing.assert_allclose(late[k][0], on_time[k][0], rtol=0, atol=1e-11)
            np.testing.assert_allclose(late[k][1], on_time[k][1], rtol=0, atol=1e-15)
            checked += 1
    assert checked > 100
    # a filter that fuses each pose on arrival as if it were current does differ
    stale = np.zeros_like(meas)
    stale[lat:] = meas[:-lat]
    naive = _run_filter(imu, stale, 0, x0, n)
    assert max(np.abs(naive[k][0] - on_time[k][0]).max() for k in range(lat, n)) > 1e-6


def _estimated(seed, *overrides):
    return load_config("paper", ["sensing.state_source=estimated", f"seed={seed}",
                                 *overrides])


def _draw_from_prior(cfg, rng):
    """Truth drawn from the filter's prior: initial biases and initial estimate errors."""
    u = cfg.sensing.ukf
    cfg.sensing.imu.acc_bias_mps2 = rng.normal(0.0, u.initial_acc_bias_std_mps2, 3)
    cfg.sensing.imu.gyro_bias_radps = rng.normal(0.0, u.initial_gyro_bias_std_radps, 3)
    u.initial_position_error_m = rng.normal(0.0, u.initial_position_std_m, 3)
    u.initial_velocity_error_mps = rng.normal(0.0, u.initial_velocity_std_mps, 3)
    u.initial_attitude_error_rad = rng.normal(0.0, u.initial_attitude_std_rad, 3)
    return cfg


def test_ukf_is_consistent_over_monte_carlo_runs_of_hover_and_push():
    """Average NEES over M closed-loop runs (hover, push, settling) inside the two-sided 95 %
    chi-square bounds at nearly every logged instant, and the NIS of the fused poses has the
    mean of a chi-square with 6 dof."""
    M = 40
    rng = np.random.default_rng(5)
    cfgs = [_draw_from_prior(_estimated(s), rng) for s in range(M)]
    scen = []
    for c in cfgs:
        sc = Scenario.hover(c, 4.0, wrenches=c.experiments.hover_push.push)
        sc.log_every = 10
        scen.append(sc)
    logs = simulate_batch(cfgs, scen)
    nees = np.array([lg["est_nees"] for lg in logs])
    anees = nees.mean(axis=0)
    lo, hi = st.chi2.ppf([0.025, 0.975], 15 * M) / M
    inside = np.mean((anees > lo) & (anees < hi))
    # a consistent filter has its ANEES inside the 95 % band at 95 % of the instants (0.985
    # measured); the instants are serially correlated, so the fraction scatters more than a
    # binomial one would: 0.90 is the allowance for that, not for an inconsistency
    assert inside > 0.90, (inside, anees.min(), anees.max())
    # each run's time-averaged NEES is one independent sample per run: their mean lies
    # within the 99 % t-interval of 15 (the band of a single instant would be far looser)
    per_run = nees.mean(axis=1)
    t_stat = (per_run.mean() - 15.0) / (per_run.std(ddof=1) / np.sqrt(M))
    assert abs(t_stat) < st.t.ppf(0.995, M - 1), (per_run.mean(), t_stat)
    nis = np.concatenate([lg["est_nis"] for lg in logs])
    nis = nis[np.isfinite(nis)]
    assert len(nis) > 1000
    # innovations of a consistent filter are white: the NIS samples are independent
    lo, hi = st.chi2.ppf([0.005, 0.995], 6 * len(nis)) / len(nis)
    assert lo < nis.mean() < hi, (nis.mean(), lo, hi)


def test_ukf_converges_from_a_wrong_initial_state():
    c = _estimated(1, "sensing.ukf.initial_position_error_m=[0.2, -0.15, 0.1]",
                   "sensing.ukf.initial_attitude_error_rad=[0.2, -0.2, 0.3]",
                   "sensing.ukf.initial_position_std_m=0.2",
                   "sensing.ukf.initial_attitude_std_rad=0.3")
    log = simulate(c, Scenario.hover(c, 3.0))
    t = log.t
    pos_err = np.linalg.norm(log["q_meas"][:, :3] - log["p"], axis=1)
    att_err = np.abs(log["q_meas"][:, 3:] - log["eta"]).max(axis=1)
    assert pos_err[0] > 0.2 and att_err[0] > 0.19
    late = t > 0.5
    assert pos_err[late].max() < 5e-3
    assert att_err[late].max() < 1e-2
    sig = log["est_sigma"]
    # the errors end inside their 3-sigma bounds, and the covariance came down
    assert np.all(np.abs(log["q_meas"][-1, :3] - log["p"][-1]) < 3 * sig[-1, :3])
    assert sig[-1, 0] < 0.01 * sig[0, 0]


def test_mocap_dropout_grows_the_covariance_and_the_estimate_does_not_jump():
    c = _estimated(2, "sensing.mocap.dropout_windows_s=[[1.0, 1.5]]")
    log = simulate(c, Scenario.hover(c, 2.5, wrenches=c.experiments.hover_push.push))
    t = log.t
    sig_p = log["est_sigma"][:, 0]
    during = (t >= 1.0 + 0.02) & (t < 1.5)
    assert np.all(np.diff(sig_p[during]) > 0.0)              # grows without poses
    before = sig_p[(t > 0.8) & (t < 1.0)].max()
    peak = sig_p[(t >= 1.49) & (t < 1.52)].max()
    assert peak > 3.0 * before
    assert log["mocap_age"][(t > 1.49) & (t < 1.505)].max() > 0.49
    err = log["q_meas"][:, :3] - log["p"]
    sig3 = log["est_sigma"][:, :3]
    assert np.all(np.abs(err[t > 0.3]) < 4.0 * sig3[t > 0.3])  # errors within their bounds
    # when poses return (first fused at 1.5 s + latency), the estimate moves by a step
    # consistent with its covariance, and the covariance shrinks back
    back = int(np.flatnonzero(np.isfinite(log["est_nis"]) & (t > 1.5))[0])
    jump = np.abs((log["q_meas"][back, :3] - log["q_meas"][back - 1, :3])
                  - (log["p"][back] - log["p"][back - 1]))
    assert np.all(jump < 4.0 * sig3[back - 1])
    assert jump.max() < 2e-3
    assert sig_p[t > 2.0].max() < 1.5 * before


def test_estimated_run_is_resumable_and_batch_independent():
    c = _estimated(3)
    sc = Scenario.hover(c, 1.0, wrenches=c.experiments.hover_push.push)
    a = simulate(c, sc, chunk_s=0.0137)
    b = simulate_batch([load_config("paper"), c], [sc, sc])[1]
    assert np.array_equal(a.data, b.data, equal_nan=True)


def test_estimator_needs_a_positive_pose_noise():
    with pytest.raises(ValueError, match=r"sensing\.mocap\.position_std_m|mocap\.position_std_m"):
        _estimated(0, "sensing.mocap.position_std_m=0.0")
    c = load_config("paper", ["sensing.mocap.attitude_std_rad=0.0"])    # fine on the true state
    with pytest.raises(ValueError, match=r"attitude_std_rad must be > 0"):
        c.sensing.state_source = "estimated"
    c = _estimated(0, "sensing.mocap.rate_hz=2000")
    with pytest.raises(ValueError, match=r"rates\.control_hz"):
        simulate(c, Scenario.hover(c, 0.1))
    with pytest.raises(ValueError, match="dropout_windows_s"):
        _estimated(0, "sensing.mocap.dropout_windows_s=[[1.0, 0.5]]")
