"""Position tracker (73)-(76), corrected: hover thrust, small-angle inversion, saturation."""

import math

import numpy as np

from aphi import PositionTracker, load_config
from aphi.control.tracker import soft_saturation
from conftest import rot

E3 = np.array([0.0, 0.0, 1.0])


def test_hover_thrust_and_level_attitude(paper):
    trk = PositionTracker(paper.vehicle, paper.tracker)
    eta_star, u_o = trk.command(np.r_[0, 0, -1, 0, 0, 0], np.zeros(6), np.r_[0, 0, -1])
    np.testing.assert_allclose(u_o, [paper.vehicle.m * paper.vehicle.g, 0, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(eta_star, [0, 0, paper.tracker.psi_star_rad], atol=0)


def test_commanded_attitude_produces_desired_acceleration():
    """At the commanded attitude, thrust u_o,t gives the acceleration a_d of the tracker law,
    up to the cubic error of the soft saturation (small a_d) — for any yaw."""
    cfg = load_config("paper")
    rng = np.random.default_rng(4)
    m, g = cfg.vehicle.m, cfg.vehicle.g
    for _ in range(50):
        psi = rng.uniform(-3, 3)
        cfg.tracker.psi_star_rad = psi
        trk = PositionTracker(cfg.vehicle, cfg.tracker)
        dp = rng.normal(size=3) * 2e-3
        kp = cfg.tracker.K_p_pos
        a_d = kp * dp
        eta = np.array([0.0, 0.0, psi])
        for _ in range(30):                          # fixed point: attitude = its command
            eta_star, u_o = trk.command(np.r_[np.zeros(3), eta], np.zeros(6), dp)
            eta = eta_star
        acc = -u_o[0] * rot(eta) @ E3 / m + g * E3
        np.testing.assert_allclose(acc, a_d, atol=1e-5 * np.abs(a_d).max() + 1e-12)


def test_soft_saturation_slope_one_and_bound():
    s_max = math.sin(0.52326)
    assert abs(soft_saturation(1e-6, s_max) / 1e-6 - 1.0) < 1e-9
    for s in (1.0, 10.0, 1e6):
        assert soft_saturation(s, s_max) < s_max
        assert soft_saturation(-s, s_max) > -s_max
    trk = PositionTracker(load_config("paper").vehicle, load_config("paper").tracker)
    eta_star, _ = trk.command(np.zeros(6), np.zeros(6), np.r_[100.0, -100.0, 0.0])
    assert np.all(np.abs(eta_star[:2]) < 0.52326)


def test_the_contact_torque_feed_forward_keeps_a_press_static():
    """A press on a flat ceiling at the tool's lever arm: the target's attitude stiffness
    tilts the vehicle by K_p^-1 tau and the tilted thrust pushes it sideways; with the
    feed-forward eta* - K_p^-1 tau the attitude stays level and the tip stays within 1 cm."""
    from aphi import load_config
    from aphi.experiments.ceiling import case_configs, phases
    from aphi.experiments.ceiling.cross_check import flat_config, static_press_scenario
    from aphi.sim.simulator import simulate_batch

    out = {}
    for ff in (False, True):
        cfg = load_config("paper", [f"tracker.contact_torque_feedforward={str(ff).lower()}"])
        big = flat_config(case_configs(cfg)["big"])
        log = simulate_batch([big], [static_press_scenario(big)])[0]
        w = log.t >= phases(big)["approach_end"] + 0.5
        assert np.all(log["f_normal"][w] > 0.0) or not ff        # in contact throughout
        out[ff] = (np.ptp(log["p"][w, :2], axis=0).max(),
                   np.abs(log["eta"][w, :2].mean(axis=0)).max())         # the steady tilt
    assert out[False][0] > 0.2                                   # the drift it removes
    assert out[True][0] < 0.01 and out[True][1] < 0.25 * out[False][1]


def test_the_feed_forward_keeps_the_slide_on_its_line():
    """Sliding on the flat ceiling: the friction at the tool tip, off the yaw axis by the tool's
    lateral offset, is a yaw torque ``(r x F)_z = r_y mu f_n``; the target's yaw stiffness
    turns the vehicle by ``K_p,zz^-1 tau_z`` and the tip swings across the slide. With the
    feed-forward on all three angles the yaw stays within a tenth of that and the tip within
    3 cm of its line, the press (before the slide) within 1 cm of where it started; without it
    the press alone moves the tip by more than 10 cm."""
    from aphi import load_config
    from aphi.experiments.ceiling import (
        case_configs,
        ceiling_scenario,
        phases,
        press_and_slide_geometry,
    )
    from aphi.experiments.ceiling.cross_check import flat_config
    from aphi.sim.simulator import simulate_batch

    out = {}
    for ff in (False, True):
        cfg = load_config("paper", [f"tracker.contact_torque_feedforward={str(ff).lower()}"])
        big = flat_config(case_configs(cfg)["big"])
        log = simulate_batch([big], [ceiling_scenario(big)])[0]
        ph = phases(big)
        slide = (log.t >= ph["slide_start"] + 3.0) & (log.t <= ph["slide_end"])
        assert np.all(log["f_normal"][slide] > 0.0)
        tau_z = float(log["w_ext"][slide, 5].mean())            # true contact yaw torque
        out[ff] = (press_and_slide_geometry(big, log), float(log["eta"][slide, 2].mean()), tau_z)
    K_zz = np.asarray(big.idapbc.K_p)[2, 2]
    # friction (at most mu f_n, against the slide) at the tip's lateral offset: the yaw torque
    # has the sign of r_y and at most its size
    bound = abs(big.vehicle.tool.tip_body_m[1] * big.contact.friction_mu * 2.0)
    for ff in (False, True):
        tau = out[ff][2]
        assert np.sign(tau) == np.sign(big.vehicle.tool.tip_body_m[1])
        assert 0.5 * bound < abs(tau) < 1.05 * bound
    yaw_static = out[False][2] / K_zz            # the target at rest: K_p (eta - eta*) = tau
    assert abs(out[False][1] - yaw_static) < 0.05 * abs(yaw_static)
    assert abs(out[True][1]) < 0.1 * abs(out[True][2] / K_zz)
    assert out[False][0]["press_tip_drift_m"] > 0.1
    assert out[True][0]["press_tip_drift_m"] < 0.01
    assert out[True][0]["slide_lateral_excursion_m"] < 0.03
