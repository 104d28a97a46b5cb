"""Tool-tip contact against statics and energy: no force without penetration, the pressed
normal force equals the controller's pressing force, sliding friction equals mu f_n, a bounce
never creates energy, converged physics step, the MuJoCo cross-check, and bad input."""

import math

import numpy as np
import pytest

from aphi import ConfigError, load_config
from aphi.experiments.ceiling import case_configs, ceiling_metrics, ceiling_scenario
from aphi.sim import Scenario, simulate, simulate_batch
from aphi.sim.contact import Contact, ceiling_height, tip_contact_force

FLAT = np.array([[-1.0, -2.0], [2.0, -2.0]])


def _force(p, v, k=5e4, lam=10.0, mu=0.3, eps=0.005, prof=FLAT):
    out = np.empty(3)
    law = Contact(enabled=1, k=k, lam=lam, mu=mu, v_eps=eps, profile=prof, n=len(prof),
                  r_tip=np.zeros(3), t_off=np.inf)
    fn, delta = tip_contact_force(law, np.asarray(p, float), np.asarray(v, float), out)
    return out, fn, delta


def test_no_force_without_penetration():
    for z in (-1.9, -2.0):                           # below the ceiling, or just touching
        f, fn, _ = _force([0.0, 0.0, z], [0.1, 0.0, -1.0])
        assert fn == 0.0 and np.all(f == 0.0)
    f, fn, _ = _force([5.0, 0.0, -2.5], [0, 0, 0])   # outside the profile: no ceiling
    assert fn == 0.0 and np.all(f == 0.0)
    f, fn, _ = _force([0.0, 0.0, -2.001], [0.0, 0.0, 100.0])  # separating fast: never pulls
    assert fn == 0.0 and np.all(f == 0.0)


def test_normal_along_the_profile_normal_and_friction_is_mu_fn():
    prof = np.array([[0.0, -2.0], [1.0, -1.9]])      # slope 0.1 (the surface comes down)
    inside, zc, s = ceiling_height(prof, 2, 0.5)
    assert inside and abs(zc + 1.95) < 1e-15 and abs(s - 0.1) < 1e-15
    n = np.array([-0.1, 0.0, 1.0]) / math.sqrt(1.01)
    f, fn, delta = _force([0.5, 0.0, -1.951], [0.0, 0.0, 0.0], lam=0.0, prof=prof)
    np.testing.assert_allclose(delta, 0.001 / math.sqrt(1.01), rtol=1e-12)
    np.testing.assert_allclose(f, 5e4 * delta * n, rtol=1e-12)
    v_t = np.array([0.3, 0.0, 0.03])                 # along the surface (v . n = 0)
    f, fn, _ = _force([0.5, 0.0, -1.951], v_t, lam=0.0, prof=prof)
    ft = f - fn * n
    np.testing.assert_allclose(ft @ n, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ft), 0.3 * fn, rtol=2e-4)   # v_t >> v_eps
    np.testing.assert_allclose(ft / np.linalg.norm(ft), -v_t / np.linalg.norm(v_t), atol=1e-12)


def test_a_tip_inside_near_an_end_is_pushed_out_through_the_end_face():
    """The ceiling is a solid over its profile: a tip 5 cm above the underside's level but
    3 mm inside an end is 3 mm into that end face (force k delta along x, outwards), not
    5 cm into the underside; with the underside the nearer face nothing changes."""
    k = 5e4
    for x, n_x in ((2.0 - 0.003, 1.0), (-1.0 + 0.003, -1.0)):
        f, _, delta = _force([x, 0.0, -2.05], [0.0, 0.0, 0.0], k=k, lam=0.0, mu=0.0)
        np.testing.assert_allclose(delta, 0.003, rtol=1e-9)
        np.testing.assert_allclose(f, [n_x * k * 0.003, 0.0, 0.0], rtol=1e-9)
    f, _, delta = _force([2.0 - 0.003, 0.0, -2.002], [0.0, 0.0, 0.0], k=k, lam=0.0, mu=0.0)
    np.testing.assert_allclose(delta, 0.002, rtol=1e-9)             # the underside is nearer
    np.testing.assert_allclose(f, [0.0, 0.0, k * 0.002], rtol=1e-9)


def _bounce(lam, mu, vx=0.0, steps=4000, h=1e-5):
    """A 0.5 kg point mass thrown up into the ceiling (no gravity), RK4."""
    m = 0.5

    def rhs(y):
        f, _, _ = _force(y[:3], y[3:], lam=lam, mu=mu)
        return np.r_[y[3:], f / m]

    y = np.array([0.0, 0.0, -1.999, vx, 0.0, -0.5])
    energy = []
    for _ in range(steps):
        k1 = rhs(y)
        k2 = rhs(y + 0.5 * h * k1)
        k3 = rhs(y + 0.5 * h * k2)
        k4 = rhs(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        pen = max(0.0, -2.0 - y[2])
        energy.append(0.5 * m * y[3:] @ y[3:] + 0.5 * 5e4 * pen**2)
    return np.array(energy), y


def test_contact_never_creates_energy():
    e0 = 0.5 * 0.5 * 0.25
    energy, y = _bounce(lam=0.0, mu=0.0)
    assert y[5] > 0.49                                # bounced back
    np.testing.assert_allclose(energy, e0, rtol=1e-6)  # elastic: conserved
    for lam, mu, vx in ((10.0, 0.0, 0.0), (0.0, 0.3, 0.2), (10.0, 0.3, 0.2)):
        e0x = 0.5 * 0.5 * (0.25 + vx**2)
        energy, _ = _bounce(lam, mu, vx)
        assert np.all(energy <= e0x * (1 + 1e-9))     # never above the start
        assert np.all(np.diff(energy) <= 1e-12)       # and never increasing
        assert energy[-1] < 0.99 * e0x


def _flat_cfg(extra=()):
    return load_config("paper", ["experiments.ceiling.surface.table=[[-2.0, -2.0], [2.0, -2.0]]",
                                 "experiments.ceiling.margin_m=1.0",
                                 "experiments.ceiling.wrench_source='true'", *extra])


def test_pressed_against_flat_ceiling_normal_force_equals_pressing_force():
    """Statics of the vertical force balance at rest: thrust (m g - m a_d,z + f_press), gravity
    and the contact: f_n = f_press - m a_d,z, a_d,z = K_p,z (z_d - z) - K_d,z v_z (the z loop
    is a soft spring about its set point; a tilt moves the tip relative to the CoM by
    millimetres)."""
    cfg = _flat_cfg(["experiments.ceiling.press_force_N=3.0"])
    c = case_configs(cfg)["big"]
    sc = ceiling_scenario(c)
    ref = sc.reference[:3].copy()                     # approach and hold: no slide
    ref = np.vstack([ref, ref[-1] + [4.0, 0, 0, 0, 0]])
    log = simulate(c, Scenario(reference=ref, duration_s=ref[-1, 0], ceiling=sc.ceiling))
    late = log.t > log.t[-1] - 1.0
    assert np.all(log["penetration"][late] > 0)
    m, g = c.vehicle.m, c.vehicle.g
    eta = log["eta"][late]
    thrust_up = log["u"][late, 0] * np.cos(eta[:, 0]) * np.cos(eta[:, 1])
    z_dd = np.gradient(log["v"][:, 2], log.t)[late]
    # Newton, vertical: the ceiling carries what the thrust pushes beyond the weight
    np.testing.assert_allclose(log["f_normal"][late], thrust_up - m * g + m * z_dd, rtol=2e-3)
    # ... which is the pressing force set by the controller, up to the z loop's soft spring
    trk = c.tracker
    spring = m * (trk.K_p_pos[2] * np.abs(log["p_d"][late, 2] - log["p"][late, 2])
                  + trk.K_d_pos[2] * np.abs(log["v"][late, 2]))
    assert np.all(np.abs(log["f_normal"][late] - 3.0) <= spring + 0.02)
    assert spring.max() < 0.1 * 3.0
    np.testing.assert_allclose(log["w_tip"][late, 2], log["f_normal"][late], rtol=1e-9)


def test_sliding_friction_equals_mu_times_normal_force():
    cfg = _flat_cfg()
    c = case_configs(cfg)["big"]
    log = simulate(c, ceiling_scenario(c))
    fc = log["f_contact"]
    fn = log["f_normal"]
    speed = np.linalg.norm(log["v"][:, :2], axis=1)
    sliding = (fn > 0.5) & (speed > 0.05)
    assert sliding.sum() > 1000
    ratio = np.linalg.norm(fc[sliding, :2], axis=1) / fn[sliding]
    np.testing.assert_allclose(np.median(ratio), c.contact.friction_mu, rtol=0.01)


def test_true_wrench_source_includes_the_contact():
    """With ``wrench_source = true`` the controller gets the complete true wrench at the CoM,
    the tool-tip contact included (the F/T-free ideal of the ceiling scan)."""
    cfg = load_config("paper")
    cfg.experiments.ceiling.wrench_source = "true"
    c = case_configs(cfg)["big"]
    sc = ceiling_scenario(c)
    log = simulate(c, Scenario(reference=sc.reference, duration_s=8.0, ceiling=sc.ceiling))
    con = log["penetration"] > 0
    assert con.sum() > 1000 and np.median(np.abs(log["w_ext"][con, 2])) > 1.0
    np.testing.assert_array_equal(log["w_ctrl"], log["w_ext"])


def test_ceiling_metrics_converged_in_the_physics_step():
    """Halving the physics step (4 -> 8 kHz) changes the metrics by less than the stated
    tolerances: contact-loss fraction 0.02 (absolute), mean normal force 1 %, force std 5 %
    for the case that keeps contact."""
    runs = {}
    for hz in (4000.0, 8000.0):
        cfg = load_config("paper", [f"experiments.ceiling.physics_hz={hz}"])
        cases = case_configs(cfg)
        logs = simulate_batch(list(cases.values()), [ceiling_scenario(c) for c in cases.values()])
        runs[hz] = {n: ceiling_metrics(c, lg) for (n, c), lg in zip(cases.items(), logs,
                                                                     strict=True)}
    a, b = runs[4000.0], runs[8000.0]
    for name in ("small", "big"):
        assert abs(a[name]["contact_loss_fraction"] - b[name]["contact_loss_fraction"]) < 0.02
        np.testing.assert_allclose(a[name]["normal_force_mean_N"],
                                   b[name]["normal_force_mean_N"], rtol=0.01)
    np.testing.assert_allclose(a["big"]["normal_force_std_N"], b["big"]["normal_force_std_N"],
                               rtol=0.05)
    assert b["big"]["contact_loss_fraction"] <= b["small"]["contact_loss_fraction"]


def test_mujoco_statics_and_sensor_sign():
    pytest.importorskip("mujoco")
    from aphi.sim.mujoco_backend import simulate_mujoco

    cfg = _flat_cfg(["experiments.ceiling.press_force_N=3.0", "physics='mujoco'"])
    c = case_configs(cfg)["big"]
    sc = ceiling_scenario(c)
    ref = sc.reference[:3].copy()
    ref = np.vstack([ref, ref[-1] + [4.0, 0, 0, 0, 0]])
    log = simulate_mujoco(c, Scenario(reference=ref, duration_s=ref[-1, 0], ceiling=sc.ceiling))
    late = log.t > log.t[-1] - 3.0
    m, g = c.vehicle.m, c.vehicle.g
    eta = log["eta"][late]
    thrust_up = log["u"][late, 0] * np.cos(eta[:, 0]) * np.cos(eta[:, 1])
    z_dd = np.gradient(log["v"][:, 2], log.t)[late]
    balance = thrust_up - m * g + m * z_dd
    expect = balance.mean()
    assert abs(expect - 3.0) < 0.3                     # the controller presses with ~3 N
    # the sensor reading, sign-flipped to aphi's convention (tool on robot), at the tip,
    # carries the vertical balance, and MuJoCo's contact normal force agrees: within 2 %, or
    # within 3 standard errors of the mean (6 windows of 0.5 s) of the flickering contact
    # (MuJoCo's capsule-on-heightfield contact chatters by a few newtons)
    for signal, rtol in ((log["w_tip"][late, 2], 0.02), (log["f_normal"][late], 0.05)):
        d = np.array([w.mean() for w in np.array_split(signal - balance, 6)])
        assert abs(d.mean()) <= max(rtol * expect, 3.0 * d.std(ddof=1) / np.sqrt(6)), d


@pytest.mark.parametrize("override,needle", [
    ("experiments.ceiling.surface.table=[[0,-2],[0.5,-2],[0.4,-2]]", "strictly increasing"),
    ("contact.stiffness_N_per_m=-1", "contact.stiffness_N_per_m"),
    ("contact.friction_mu=-0.1", "contact.friction_mu"),
    ("experiments.ceiling.surface.bulge_center_m=1.2", "bulge must lie on the ceiling"),
    ("experiments.ceiling.margin_m=-0.1", "margin_m"),
])
def test_contact_bad_input(override, needle):
    with pytest.raises(ConfigError, match=needle):
        load_config("paper", [override])


def test_set_point_outside_the_profile_is_refused():
    cfg = load_config("paper", ["experiments.ceiling.margin_m=1.0"])
    with pytest.raises(ValueError, match="no ceiling to slide along"):
        ceiling_scenario(case_configs(cfg)["big"])
    with pytest.raises(ValueError, match="function of the horizontal position"):
        Scenario(reference=np.zeros((1, 4)), duration_s=1.0,
                 ceiling=np.array([[0.0, -2.0], [0.0, -2.1]]))


@pytest.mark.parametrize("min_gap", [1, 2, 5])
def test_contact_losses_are_the_gaps_after_a_touch(min_gap):
    """The ceiling's lift-off count: the runs of no contact that follow a contact sample and
    last at least ``min_gap`` samples (a trailing one too, a leading one never), counted here
    by walking the samples, against the metric's numpy form, on random sequences and on
    hand cases."""
    from aphi.experiments.ceiling.scenario import _count_losses

    def walk(contact):
        n, gap, touched = 0, 0, False
        for c in contact:
            if c:
                n += touched and gap >= min_gap
                touched, gap = True, 0
            else:
                gap += 1
        return n + (touched and gap >= min_gap)

    rng = np.random.default_rng(min_gap)
    for _ in range(1000):
        c = rng.uniform(size=int(rng.integers(0, 40))) < rng.uniform()
        assert _count_losses(c, min_gap) == walk(c)
    g = [False] * min_gap
    assert _count_losses(np.array([*g, True, *g, True, *g]), min_gap) == 2
    assert _count_losses(np.array(g + g), min_gap) == 0
    assert _count_losses(np.array([True, *([False] * (min_gap - 1)), True]), min_gap) == 0
