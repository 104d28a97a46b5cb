"""The simulated closed loop against closed-form physics: the rotational mass-spring-damper,
the energy balance of Proposition 2 (converging with the sampling period), hover equilibrium,
lever-arm statics, determinism of chunked and batched runs, and clean failure."""

import itertools
import math

import numpy as np
import pytest

from aphi import load_config
from aphi.config import WrenchProfileConfig
from aphi.experiments.metrics import energy_balance
from aphi.sim import Scenario, SimulationError, simulate, simulate_batch


def _msd_step(t, N, D, K, tau0):
    """Closed-form step response of N y'' + D y' + K y = tau0 from rest (underdamped)."""
    wn = math.sqrt(K / N)
    zeta = D / (2 * math.sqrt(K * N))
    wd = wn * math.sqrt(1 - zeta**2)
    return tau0 / K * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                    + zeta / math.sqrt(1 - zeta**2)
                                                    * np.sin(wd * t)))


def _torque_step_run(control_hz, N_yy=0.02):
    cfg = load_config("paper", [
        "tracker.K_p_pos=[0.0, 0.0, 9.0]", "tracker.K_d_pos=[0.0, 0.0, 6.0]",
        f"rates.control_hz={control_hz}", f"rates.physics_hz={2 * control_hz}",
        f"idapbc.N=[0.008, {N_yy}, 0.0274]"])
    push = WrenchProfileConfig(profile="step", start_s=0.0, torque_body_Nm=[0.0, 0.05, 0.0],
                               point="com")
    return cfg, simulate(cfg, Scenario.hover(cfg, 2.0, wrenches=[push]))


def test_pitch_follows_closed_form_mass_spring_damper():
    """With the horizontal tracker off (eta* = 0), a body pitch torque step gives exactly the
    step response of N theta'' + K_bar_R theta' + K_p theta = tau (eq. 28); the only error is
    the zero-order hold: first order in the control period, and Richardson extrapolation of
    two rates removes it down to second-order size."""
    errs, thetas = [], {}
    for hz in (250.0, 500.0, 1000.0):
        cfg, log = _torque_step_run(hz)
        g = cfg.idapbc
        ref = _msd_step(log.t, g.N[1, 1], g.K_bar_R[1, 1], g.K_p[1, 1], 0.05)
        assert np.abs(log["eta_star"]).max() == 0.0
        assert np.abs(log["eta"][:, 0]).max() < 1e-12      # roll untouched
        errs.append(np.abs(log["eta"][:, 1] - ref).max() / np.abs(ref).max())
        thetas[hz] = (log.t, log["eta"][:, 1], ref)
    assert errs[-1] < 5e-3, errs                         # ZOH at 1 kHz: about 0.3 %
    assert errs[0] / errs[1] > 1.8 and errs[1] / errs[2] > 1.8, errs  # first order in dt
    _t1, th1, ref1 = thetas[1000.0]
    _, th2, _ = thetas[500.0]
    extrapolated = 2.0 * th1[::2] - th2
    rich = np.abs(extrapolated - ref1[::2]).max() / np.abs(ref1).max()
    assert rich < 0.05 * errs[-1], (rich, errs)


def test_energy_balance_converges_with_sampling_period():
    """Proposition 2: dH_d/dt = -q_dot^T R_d q_dot + supplied power. The simulated residual is
    the zero-order hold's and halves with the control period."""
    res = []
    for hz in (250.0, 500.0, 1000.0, 2000.0):
        cfg = load_config("paper", [f"rates.control_hz={hz}", f"rates.physics_hz={2 * hz}"])
        hp = cfg.experiments.hover_push
        log = simulate(cfg, Scenario.hover(cfg, 4.0, wrenches=hp.push))
        eb = energy_balance(log)
        assert eb["dissipated_J"] > 0.05          # the push really injects and removes energy
        res.append(eb["residual_relative"])
    assert res[2] < 5e-3, res
    for a, b in itertools.pairwise(res):
        assert a / b > 1.7, res


def test_hover_is_an_equilibrium(paper):
    log = simulate(paper, Scenario.hover(paper, 2.0))
    np.testing.assert_allclose(log["p"], log["p_d"], atol=1e-12)
    np.testing.assert_allclose(log["u"][:, 0], paper.vehicle.m * paper.vehicle.g, rtol=1e-14)
    np.testing.assert_allclose(log["u"][:, 1:], 0.0, atol=1e-14)


def test_push_at_tool_tip_is_the_lever_arm_wrench(paper):
    """A downward force at the tip of Fig. 3 = that force at the CoM plus r x f, r = d_s + d_l."""
    r = paper.vehicle.tool.tip_body_m
    np.testing.assert_allclose(r, [0.2 / math.sqrt(2), -0.2 / math.sqrt(2), -0.2], atol=1e-12)
    push = WrenchProfileConfig(profile="pulse", start_s=0.0, duration_s=1.0,
                               force_world_N=[0.0, 0.0, 2.0])
    log = simulate(paper, Scenario.hover(paper, 0.0005, wrenches=[push]))
    np.testing.assert_allclose(log["w_ext"][0], np.r_[0, 0, 2.0, np.cross(r, [0, 0, 2.0])],
                               atol=1e-12)


@pytest.mark.parametrize("profile,expect", [
    ("step", lambda s: 1.0), ("pulse", lambda s: float(s < 0.3)),
    ("half_sine", lambda s: math.sin(math.pi * s / 0.3) if s < 0.3 else 0.0),
    ("ramp", lambda s: min(s / 0.3, 1.0)),
])
def test_profiles_shapes(paper, profile, expect):
    push = WrenchProfileConfig(profile=profile, start_s=0.2, duration_s=0.3,
                               force_world_N=[1.0, 0.0, 0.0], point="com")
    log = simulate(paper, Scenario.hover(paper, 1.0, wrenches=[push]))
    want = [0.0 if t < 0.2 else expect(t - 0.2) for t in log.t]
    np.testing.assert_allclose(log["w_ext"][:, 0], want, atol=1e-12)


def test_table_profile_interpolates(paper):
    push = WrenchProfileConfig(profile="table", start_s=0.1,
                               table=[[0, 0, 0, 0, 0, 0, 0], [0.2, 0, 0, 4.0, 0, 0, 0],
                                      [0.4, 0, 0, 0, 0, 0, 0]], point="com")
    log = simulate(paper, Scenario.hover(paper, 0.6, wrenches=[push]))
    fz = log["w_ext"][:, 2]
    t = log.t
    np.testing.assert_allclose(fz, np.interp(t - 0.1, [0, 0.2, 0.4], [0, 4, 0], left=0, right=0),
                               atol=1e-12)


def test_chunked_and_batched_runs_are_identical(paper):
    hp = paper.experiments.hover_push
    sc = Scenario.hover(paper, 2.0, wrenches=hp.push)
    a = simulate(paper, sc, chunk_s=0.013)
    b = simulate(paper, sc, chunk_s=5.0)
    other = paper.model_copy(deep=True)
    other.idapbc.N = np.diag([0.03, 0.03, 0.0274])
    c = simulate_batch([other, paper, other], [sc, sc, sc])
    assert np.array_equal(a.data, b.data, equal_nan=True)
    assert np.array_equal(a.data, c[1].data, equal_nan=True)
    assert np.array_equal(c[0].data, c[2].data, equal_nan=True)


def test_grouped_runs_equal_one_batch_and_free_each_group(paper):
    """simulate_batches: groups of vehicles under a log budget give the logs of one batch
    (vehicles are independent), in order, and no log keeps an earlier group's array alive."""
    from aphi.sim.simulator import simulate_batches

    hp = paper.experiments.hover_push
    cfgs, scs = [], []
    for j in range(5):
        c = paper.model_copy(deep=True)
        c.idapbc.N = np.diag([0.01 + 0.005 * j, 0.01 + 0.005 * j, 0.0274])
        cfgs.append(c)
        scs.append(Scenario.hover(c, 0.4 + 0.1 * j, wrenches=hp.push))
    one = simulate_batch(cfgs, scs)
    per_log = one[-1].data.nbytes
    grouped = list(simulate_batches(cfgs, scs, log_budget_bytes=2 * per_log))
    assert len(grouped) == len(one)
    for a, b in zip(one, grouped, strict=True):
        assert np.array_equal(a.data, b.data, equal_nan=True)
    # each log's memory is its own group's (at most the budget plus one vehicle), never more
    for b in grouped:
        base = b.data.base if b.data.base is not None else b.data
        assert base.nbytes <= 3 * per_log



def test_reduced_runs_see_the_logs_of_one_batch_through_one_buffer(paper, monkeypatch):
    """simulate_reduced: each vehicle's log, seen by ``reduce`` in order, equals its log in one
    batch, although every group reuses the first group's buffer: longer runs first (a later,
    shorter group must not see the earlier rows), a diverging vehicle in a middle group (its
    log stops where it failed, with its status)."""
    import aphi.sim.simulator as simulator
    from aphi.sim.simulator import simulate_reduced

    monkeypatch.setattr(simulator, "threads", lambda: 2)     # groups of two, on any machine
    hp = paper.experiments.hover_push
    flip = WrenchProfileConfig(profile="step", start_s=0.1, torque_body_Nm=[0.0, 30.0, 0.0],
                               point="com")
    cfgs, scs = [], []
    for j in range(6):
        c = paper.model_copy(deep=True)
        c.idapbc.N = np.diag([0.01 + 0.004 * j, 0.01 + 0.004 * j, 0.0274])
        cfgs.append(c)
        scs.append(Scenario.hover(c, 0.9 - 0.1 * j, wrenches=[flip] if j == 3 else hp.push))
    one = simulate_batch(cfgs, scs, raise_on_failure=False)
    assert one[3].status != "ok" and all(lg.status == "ok" for i, lg in enumerate(one) if i != 3)
    seen: list[int] = []

    def same(i, log):
        seen.append(i)
        return (log.status == one[i].status and log.data.shape == one[i].data.shape
                and np.array_equal(log.data, one[i].data, equal_nan=True))

    budget = 2 * one[0].data.nbytes
    assert len(simulator._groups(cfgs, scs, budget)) == 3
    assert all(simulate_reduced(cfgs, scs, same, log_budget_bytes=budget))
    assert seen == list(range(6))
    assert simulate_reduced([], [], same) == []


def test_grouped_runs_check_the_memory_of_a_group(paper, monkeypatch):
    """The log memory is checked per group (what is allocated at once), not for all the
    runs: runs whose logs together exceed half of the free memory run in groups that fit;
    a group that does not fit is refused before anything runs."""
    import aphi.sim.simulator as simulator
    from aphi.sim.simulator import check_run_size, simulate_batches, simulate_reduced

    monkeypatch.setattr(simulator, "threads", lambda: 1)
    cfgs = [paper] * 6
    scs = [Scenario.hover(paper, 0.2) for _ in cfgs]
    per = check_run_size(cfgs[:1], scs[:1])
    monkeypatch.setattr(simulator, "_free_memory_bytes", lambda: 5 * per)
    with pytest.raises(ValueError, match="free memory"):
        check_run_size(cfgs, scs)                      # all of them at once do not fit
    assert len(simulate_reduced(cfgs, scs, lambda i, lg: i, log_budget_bytes=2 * per)) == 6
    assert len(list(simulate_batches(cfgs, scs, log_budget_bytes=2 * per))) == 6
    ran = []
    with pytest.raises(ValueError, match="free memory"):
        simulate_reduced(cfgs, scs, lambda i, lg: ran.append(i), log_budget_bytes=6 * per)
    assert ran == []


def test_a_vehicle_batched_with_a_longer_run_keeps_its_own_result(paper):
    """A vehicle whose run ends before a wrench that would make it diverge is "ok" however
    long the batch it runs in (the batch runs it on to its longest run)."""
    flip = WrenchProfileConfig(profile="step", start_s=0.5, torque_body_Nm=[0.0, 30.0, 0.0],
                               point="com")
    short = Scenario.hover(paper, 0.3, wrenches=[flip])
    alone = simulate(paper, short)
    long = Scenario.hover(paper, 1.0)
    batched = simulate_batch([paper, paper], [short, long])
    assert alone.status == batched[0].status == "ok"
    assert np.array_equal(alone.data, batched[0].data, equal_nan=True)

def test_divergence_stops_cleanly_without_nan_inputs(paper):
    flip = WrenchProfileConfig(profile="step", start_s=0.1, torque_body_Nm=[0.0, 30.0, 0.0],
                               point="com")
    with pytest.raises(SimulationError, match="singularity") as info:
        simulate(paper, Scenario.hover(paper, 3.0, wrenches=[flip]))
    log = info.value.log
    assert log is not None and len(log) > 10
    assert np.all(np.isfinite(log["u"]))


def test_wrench_at_an_explicit_body_point_is_r_cross_f():
    """A force applied at a body point r (3 numbers, not a named point) acts on the CoM as
    the force and the torque r x (R^T f) (rigid-body statics, with scipy's rotation): the
    same override a user types on the command line."""
    from conftest import rot

    push = ("experiments.hover_push.push=[{profile='step', start_s=0.1, "
            "force_world_N=[0.3, -0.2, 1.0], point=[0.1, -0.05, 0.02]}]")
    cfg = load_config("paper", [push])
    sc = Scenario.hover(cfg, 0.6, wrenches=cfg.experiments.hover_push.push)
    log = simulate(cfg, sc)
    on = log.t >= 0.1 - 1e-9
    f = np.array([0.3, -0.2, 1.0])
    r = np.array([0.1, -0.05, 0.02])
    np.testing.assert_allclose(log["w_ext"][on, :3], np.tile(f, (on.sum(), 1)), atol=1e-15)
    expected = np.array([np.cross(r, rot(eta).T @ f) for eta in log["eta"][on]])
    np.testing.assert_allclose(log["w_ext"][on, 3:], expected, atol=1e-12)
    assert np.abs(log["w_ext"][~on]).max() == 0.0
    # the vehicle responds to it: the torque tilts it
    assert np.abs(log["eta"][-1, :2]).max() > 1e-3
    # a body point does not pass through the F/T sensor (only the tool tip does)
    assert np.abs(log["w_tip"]).max() == 0.0
