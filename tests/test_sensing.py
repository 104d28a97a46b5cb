"""Wrench sensing against exact solutions: observer decays (expm(-c_o B^-1 t)), the mass-error
offset, rigid-body transport of the F/T wrench, the filter's DC gain and cut-off, bias
learning and freezing, the sensor in the loop, noise statistics, and bad input."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from aphi import ConfigError, load_config
from aphi.config import WrenchProfileConfig
from aphi.model.frames import rotation_zyx
from aphi.model.plant import apply_wrench_at_point
from aphi.sensing import FtPipeline, FtSensor, MomentumObserver, WrenchObserver
from aphi.sensing.ft_frames import (
    body_aligned_to_sensor,
    sensor_to_body_aligned,
    sensor_to_com,
    sensor_to_tip,
    tip_to_sensor,
)
from aphi.sensing.noise import GAUSSIAN, UNIFORM, add_noise, seed_streams
from aphi.sim import Scenario, simulate

E3 = np.array([0.0, 0.0, 1.0])


def _R(eta):
    R = np.empty((3, 3))
    rotation_zyx(np.asarray(eta, float), R)
    return R


def _constant_wrench_run(cfg, duration=1.0):
    push = WrenchProfileConfig(profile="step", start_s=0.0, force_world_N=[0.0, 0.0, 2.0],
                               torque_body_Nm=[0.0, 0.0, 0.05], point="com")
    sc = Scenario.hover(cfg, duration, wrenches=[push])
    sc.sensing = "all"
    return simulate(cfg, sc)


@pytest.mark.parametrize("c_o", [5.0, [3.0, 6.0, 9.0, 0.02, 0.05, 0.2]])
def test_observer_error_follows_matrix_exponential(c_o):
    """Constant wrench, exact model, no noise: e(t) = expm(-c_o B^-1 t) e(0), per channel."""
    cfg = load_config("paper")
    cfg.sensing.observer.c_o = c_o
    log = _constant_wrench_run(cfg)
    e = log["w_observer"] - log["w_ext"]
    c = np.full(6, c_o) if np.isscalar(c_o) else np.asarray(c_o)
    B = np.diag([cfg.vehicle.m] * 3 + list(np.diag(cfg.vehicle.M_qr)))   # level: T = I
    e0 = -log["w_ext"][0]
    for k in (5, 50, 300, 900):
        pred = expm(-np.diag(c) @ np.linalg.inv(B) * log.t[k]) @ e0
        np.testing.assert_allclose(e[k], pred, atol=1e-6 + 1e-4 * np.abs(e0).max())
    # the decay rates measured from the log (f_z and tau_z are the excited channels) are
    # c_i / B_ii; with one scalar gain the rotational channel is m / M_zz (54) times faster
    dt = float(log.t[1] - log.t[0])
    measured = {}
    for i in (2, 5):
        rate = c[i] / B[i, i]
        k = max(1, round(1.0 / (rate * dt)))              # about one time constant
        measured[i] = -np.log(e[k, i] / e0[i]) / log.t[k]
        assert measured[i] == pytest.approx(rate, rel=2e-3)
    if np.isscalar(c_o):
        assert measured[5] / measured[2] == pytest.approx(B[2, 2] / B[5, 5], rel=3e-3)


def test_momentum_observer_decays_at_its_gain():
    cfg = load_config("paper")
    cfg.sensing.observer.momentum_gain = [4.0, 4.0, 4.0, 8.0, 8.0, 8.0]
    log = _constant_wrench_run(cfg)
    e = log["w_momentum"] - log["w_ext"]
    e0 = -log["w_ext"][0]
    for k in (50, 300):
        pred = np.exp(-np.array([4.0, 4, 4, 8, 8, 8]) * log.t[k]) * e0
        np.testing.assert_allclose(e[k], pred, atol=1e-6 + 1e-4 * np.abs(e0).max())


def test_observer_offset_from_mass_error_matches_analysis():
    """Hover with m_hat = (1 + d) m: the f_z estimate converges to -(m_hat - m) g as
    1 - exp(-c_o t / m_hat) (the observer's own mass sets its rate); other axes stay 0."""
    cfg = load_config("paper", ["sensing.observer.mass_error=0.05"])
    sc = Scenario.hover(cfg, 3.0)
    sc.sensing = "all"
    log = simulate(cfg, sc)
    m, g, c_o = cfg.vehicle.m, cfg.vehicle.g, cfg.sensing.observer.c_o
    pred = -0.05 * m * g * (1.0 - np.exp(-c_o * log.t / (1.05 * m)))
    np.testing.assert_allclose(log["w_observer"][:, 2], pred, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(log["w_observer"][:, [0, 1, 3, 4, 5]], 0.0, atol=1e-9)


def test_python_observer_matches_the_loop():
    cfg = load_config("paper")
    log = _constant_wrench_run(cfg, 0.3)
    obs = WrenchObserver(cfg.vehicle, c_o=cfg.sensing.observer.c_o, dt=1e-3)
    mom = MomentumObserver(cfg.vehicle, gain=cfg.sensing.observer.momentum_gain, dt=1e-3)
    q = np.c_[log["q_meas"]]
    qd = log["q_dot_meas"]
    u = log["u"]
    for k in range(len(log)):
        uk = u[k - 1] if k else u[0]
        a = obs.update(q[k], qd[k], uk)
        b = mom.update(q[k], qd[k], uk)
    np.testing.assert_allclose(a, log["w_observer"][-1], atol=1e-12)
    np.testing.assert_allclose(b, log["w_momentum"][-1], atol=1e-12)


def test_observer_is_stable_for_any_gain():
    cfg = load_config("paper")
    cfg.sensing.observer.c_o = 1e6          # forward Euler would diverge (c_o h / J >> 2)
    log = _constant_wrench_run(cfg, 0.2)
    assert np.all(np.isfinite(log["w_observer"]))
    np.testing.assert_allclose(log["w_observer"][-1], log["w_ext"][-1], atol=1e-6)


def test_ft_transforms_transport_the_wrench_rigidly():
    """Tip -> sensor (71) -> F_S (70^-1) -> F_Sb (70) -> CoM (72) equals the moment transport
    of the tip wrench to the CoM (r = d_s + d_l), and (71) is inverted exactly."""
    cfg = load_config("paper")
    tool = cfg.vehicle.tool
    R_SB = np.asarray(tool.R_sensor_to_body)
    d_s, d_l = np.asarray(tool.d_s_body_m), tool.d_l_body_m
    rng = np.random.default_rng(5)
    for _ in range(100):
        eta = rng.uniform([-1.2, -1.2, -3], [1.2, 1.2, 3])
        R = _R(eta)
        w_tip = rng.normal(size=6)
        ws, wm, ws2, com, back = (np.empty(6) for _ in range(5))
        tip_to_sensor(R, d_l, w_tip, ws)
        body_aligned_to_sensor(R_SB, ws, wm)
        sensor_to_body_aligned(R_SB, wm, ws2)
        sensor_to_com(R, d_s, ws2, com)
        expect = np.zeros(6)
        apply_wrench_at_point(w_tip[:3], w_tip[3:], d_s + d_l, R, expect)
        np.testing.assert_allclose(com, expect, atol=1e-12)
        r = R @ (d_s + d_l)                     # independent: world-frame moment transport
        np.testing.assert_allclose(R @ com[3:], np.cross(r, w_tip[:3]) + w_tip[3:], atol=1e-12)
        sensor_to_tip(R, d_l, ws2, back)
        np.testing.assert_allclose(back, w_tip, atol=1e-12)


def _pipeline(order=2, cutoff=25.0, **kw):
    cfg = load_config("paper", [f"sensing.ft_pipeline.lowpass_order={order}",
                                f"sensing.ft_pipeline.lowpass_cutoff_hz={cutoff}"]
                      + [f"sensing.ft_pipeline.{k}={v}" for k, v in kw.items()])
    return cfg, FtPipeline(cfg.sensing.ft_pipeline, cfg.vehicle.tool, 1000.0)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_lowpass_unit_dc_gain_and_cutoff(order):
    fc = 25.0
    _, p = _pipeline(order, fc, bias_initial_window_s=0.0, contact_detection="'flag'")
    t = np.arange(4000) / 1000.0
    out = np.array([p.update(np.r_[3.0 + math.sin(2 * math.pi * fc * tk), 0, 0, 0, 0, -1.5],
                             np.zeros(3), contact=True).filtered for tk in t])
    np.testing.assert_allclose(out[-1, 5], -1.5, rtol=1e-9)             # DC gain 1
    amp = 0.5 * (out[2000:, 0].max() - out[2000:, 0].min())
    assert abs(amp - 1 / math.sqrt(2)) < 0.01, amp                      # -3 dB at the cut-off


@pytest.mark.parametrize("detection", ["flag", "signal"])
def test_bias_learned_in_free_flight_and_frozen_in_contact(detection):
    """The bias converges to the sensor's true offset in free flight and does not move while in
    contact. With the contact flag that is exact; detected from the signal, the bias still
    learns during the few samples before the filtered force crosses the threshold (a leak
    bounded by the EMA weight times that partial force, < 1 mN here)."""
    cfg = load_config("paper", ["sensing.ft_sensor.noise_std=[0,0,0,0,0,0]",
                                "sensing.ft_sensor.drift_std_per_sqrt_s=[0,0,0,0,0,0]",
                                f"sensing.ft_pipeline.contact_detection='{detection}'"])
    offset = np.asarray(cfg.sensing.ft_sensor.offset)
    sensor = FtSensor(cfg.sensing.ft_sensor, cfg.vehicle.tool)
    pipe = FtPipeline(cfg.sensing.ft_pipeline, cfg.vehicle.tool, 1000.0)
    eta = np.array([0.05, -0.1, 0.3])
    tol = 1e-9 if detection == "flag" else 1e-3
    biases = []
    for k in range(4000):
        w_tip = np.r_[0.0, 0.0, 3.0, 0, 0, 0] if 2000 <= k < 3000 else np.zeros(6)
        out = pipe.update(sensor.measure(eta, w_tip)[0], eta, contact=bool(w_tip.any()))
        biases.append(out.bias)
        if k == 1999:
            np.testing.assert_allclose(out.bias, offset, atol=1e-9)   # learned in free flight
            assert not out.contact
        if k == 2500:
            assert out.contact
            np.testing.assert_allclose(out.tip, w_tip, atol=tol)      # unbiased, at the tip
    biases = np.array(biases)
    assert np.all(biases[2010:3000] == biases[2010])                   # frozen in contact
    np.testing.assert_allclose(biases[2010], offset, atol=tol)
    np.testing.assert_allclose(biases[-1], offset, atol=tol)


def test_nan_and_saturated_samples_are_held_and_flagged():
    _, p = _pipeline(0, bias_initial_window_s=0.0)
    good = p.update(np.r_[1.0, 2, 3, 0.1, 0.2, 0.3], np.zeros(3))
    bad = p.update(np.r_[np.nan, 2, 3, 0.1, 0.2, 0.3], np.zeros(3))
    sat = p.update(np.r_[500.0, 2, 3, 0.1, 0.2, 0.3], np.zeros(3), saturated=True)
    for o in (bad, sat):
        assert np.all(np.isfinite(o.com))
        np.testing.assert_array_equal(o.raw, good.raw)
    assert sat.bad_samples == 2
    cfg = load_config("paper", ["sensing.ft_sensor.range=[1,1,1,1,1,1]"])
    s = FtSensor(cfg.sensing.ft_sensor, cfg.vehicle.tool)
    w, flag = s.measure(np.zeros(3), np.r_[0, 0, 10.0, 0, 0, 0])
    assert flag and np.all(np.abs(w) <= 1.0)


def test_tool_mass_weight_is_felt_by_the_sensor():
    """Static, level: the sensor feels the tool weight m_t g (down) at the tool's CoM."""
    cfg = load_config("paper", ["sensing.ft_sensor.tool_mass_kg=0.1",
                                "sensing.ft_sensor.noise_std=[0,0,0,0,0,0]",
                                "sensing.ft_sensor.offset=[0,0,0,0,0,0]",
                                "sensing.ft_sensor.drift_std_per_sqrt_s=[0,0,0,0,0,0]"])
    s = FtSensor(cfg.sensing.ft_sensor, cfg.vehicle.tool, g=cfg.vehicle.g)
    w, _ = s.measure(np.zeros(3), np.zeros(6))
    R_SB = np.asarray(cfg.vehicle.tool.R_sensor_to_body)
    f_b = np.array([0.0, 0.0, 0.1 * cfg.vehicle.g])
    r_c = R_SB @ np.asarray(cfg.sensing.ft_sensor.tool_com_sensor_m)
    np.testing.assert_allclose(R_SB @ w[:3], f_b, atol=1e-12)
    np.testing.assert_allclose(R_SB @ w[3:], np.cross(r_c, f_b), atol=1e-12)


def test_sensor_in_the_loop_without_imperfections_equals_true_wrench():
    over = ["sensing.ft_sensor.noise_std=[0,0,0,0,0,0]", "sensing.ft_sensor.offset=[0,0,0,0,0,0]",
            "sensing.ft_sensor.drift_std_per_sqrt_s=[0,0,0,0,0,0]",
            "sensing.ft_pipeline.lowpass_order=0", "sensing.ft_pipeline.bias_initial_window_s=0",
            "sensing.ft_pipeline.contact_detection='flag'"]
    base = load_config("paper", over)
    ft = load_config("paper", [*over, "sensing.wrench_source='ft_sensor'"])
    hp = base.experiments.hover_push
    a = simulate(base, Scenario.hover(base, 4.0, wrenches=hp.push))
    b = simulate(ft, Scenario.hover(ft, 4.0, wrenches=hp.push))
    np.testing.assert_allclose(b["w_ctrl"], a["w_ctrl"], atol=1e-12)
    np.testing.assert_allclose(b["eta"], a["eta"], atol=1e-12)
    # with the default filter the response stays close (the filter lag is the difference)
    lp = load_config("paper", [*over[:3], "sensing.wrench_source='ft_sensor'"])
    c = simulate(lp, Scenario.hover(lp, 4.0, wrenches=hp.push))
    assert np.abs(c["eta"][:, 1] - a["eta"][:, 1]).max() < 0.1 * np.abs(a["eta"][:, 1]).max()


@pytest.mark.parametrize("kind", [GAUSSIAN, UNIFORM])
def test_noise_statistics_and_seeding(kind):
    level = np.array([0.5, 2.0, 0.0])
    s = seed_streams(7)
    x = np.zeros((40000, 3))
    for k in range(len(x)):
        add_noise(s, 0, kind, level, x[k])
    if kind == GAUSSIAN:
        np.testing.assert_allclose(x[:, :2].std(axis=0), level[:2], rtol=0.02)
    else:
        assert np.all(np.abs(x[:, :2]) <= level[:2])
        np.testing.assert_allclose(x[:, :2].std(axis=0), level[:2] / math.sqrt(3), rtol=0.02)
    assert np.all(x[:, 2] == 0.0)
    s2 = seed_streams(7)
    y = np.zeros(3)
    add_noise(s2, 0, kind, level, y)
    np.testing.assert_array_equal(y, x[0])


@pytest.mark.parametrize("override,needle", [
    ("sensing.observer.c_o=0", "c_o"),
    ("sensing.observer.c_o=[1,1,1,1,1,-1]", "c_o must be > 0"),
    ("sensing.observer.momentum_gain=-2", "momentum_gain"),
    ("sensing.ft_sensor.rate_hz=0", "rate_hz"),
    ("sensing.ft_pipeline.lowpass_cutoff_hz=-1", "lowpass_cutoff_hz"),
    ("sensing.ft_sensor.range=[1,1,0,1,1,1]", "range must be > 0"),
    ("sensing.wrench_source='magic'", "wrench_source"),
])
def test_sensing_bad_input(override, needle):
    with pytest.raises(ConfigError, match=needle):
        load_config("paper", [override])


def test_sensor_rates_checked_when_used():
    with pytest.raises(ConfigError, match="must divide"):
        load_config("paper", ["sensing.wrench_source='ft_sensor'",
                              "sensing.ft_sensor.rate_hz=3000"])
    with pytest.raises(ConfigError, match="Nyquist"):
        load_config("paper", ["sensing.wrench_source='ft_sensor'",
                              "sensing.ft_pipeline.lowpass_cutoff_hz=600"])
    cfg = load_config("paper")
    with pytest.raises(ValueError, match="dt must be > 0"):
        WrenchObserver(cfg.vehicle, c_o=1.0, dt=0.0)
    with pytest.raises(ValueError, match="c_o must be a positive"):
        WrenchObserver(cfg.vehicle, c_o=-1.0, dt=1e-3)
