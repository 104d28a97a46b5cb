"""Fault injection (F/T sensor, rotors, contact loss), the F/T health monitor and the
fallback to the wrench observer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aphi import load_config
from aphi.config.explicit import set_path
from aphi.config.models import FtFaultConfig, RotorFaultConfig
from aphi.sensing.ft_health import FTH_WIDTH, ft_health_record, ft_inject
from aphi.sim import Scenario, simulate_batch


def _record(kind: str, **kw):
    cfg = load_config("paper")
    set_path(cfg, "sensing.ft_faults", [FtFaultConfig(kind=kind, start_s=1.0, duration_s=0.5,
                                                      **kw)])
    return ft_health_record(cfg.sensing)


@pytest.mark.parametrize("kind", ["stuck", "nan", "dropout", "saturation", "bias_jump"])
def test_injected_samples_follow_the_fault_definition(kind):
    """Before and after the window samples pass unchanged; inside it: stuck repeats the last
    sample before the fault, nan is NaN, dropout delivers nothing, saturation clips at the
    levels and flags, bias_jump adds the offset."""
    h = _record(kind, level_N=0.5, level_Nm=0.05, bias=np.array([1.0, 2, 3, 0.1, 0.2, 0.3]))
    st = np.zeros(FTH_WIDTH)
    rng = np.random.default_rng(0)
    last_before = None
    for t in np.arange(0.9, 1.7, 0.01):
        sample = rng.normal(0.0, 1.0, 6)
        raw = sample.copy()
        delivered, sat = ft_inject(h, float(t), raw, st)
        inside = 1.0 <= t < 1.5
        if not inside:
            assert delivered and not sat
            np.testing.assert_array_equal(raw, sample)
            if t < 1.0:
                last_before = sample.copy()
            continue
        if kind == "stuck":
            np.testing.assert_array_equal(raw, last_before)
        elif kind == "nan":
            assert np.all(np.isnan(raw))
        elif kind == "dropout":
            assert not delivered
        elif kind == "saturation":
            np.testing.assert_array_equal(raw, np.clip(sample, [-0.5] * 3 + [-0.05] * 3,
                                                       [0.5] * 3 + [0.05] * 3))
            assert sat == bool(np.any(np.abs(sample[:3]) > 0.5)
                               or np.any(np.abs(sample[3:]) > 0.05))
        else:
            bias = np.array([1.0, 2, 3, 0.1, 0.2, 0.3])
            np.testing.assert_allclose(raw, sample + bias, rtol=1e-15)


def _hover(kind: str | None, fallback: bool = True, seconds: float = 3.0):
    cfg = load_config("paper")
    set_path(cfg, "sensing.wrench_source", "ft_sensor")
    set_path(cfg, "sensing.ft_fallback.enabled", fallback)
    if kind is not None:
        set_path(cfg, "sensing.ft_faults", [FtFaultConfig(kind=kind, start_s=0.9,
                                                          duration_s=1.0)])
    return cfg, Scenario.hover(cfg, seconds, wrenches=cfg.experiments.hover_push.push)


@pytest.mark.parametrize("kind,within_s", [("nan", 0.004), ("stuck", 0.012),
                                           ("dropout", 0.012)])
def test_fallback_uses_the_observer_during_the_fault_and_returns(kind, within_s):
    """The monitor detects the fault (NaN: bad_samples samples; stuck: stuck_samples
    identical samples; dropout: timeout), the controller then uses the observer's wrench
    exactly, and the F/T pipeline's again recover_s after the fault; nothing non-finite is
    applied."""
    cfg, sc = _hover(kind)
    log = simulate_batch([cfg], [sc])[0]
    fb = log["wrench_fallback"] == 1.0
    on = log.t[fb]
    assert on.size, "no fallback"
    assert 0.9 <= on[0] <= 0.9 + within_s
    assert on[-1] == pytest.approx(1.9 + cfg.sensing.ft_fallback.recover_s, abs=0.015)
    np.testing.assert_array_equal(log["w_ctrl"][fb], log["w_observer"][fb])
    late = log.t > 2.2
    np.testing.assert_array_equal(log["w_ctrl"][late], log["ft_com"][late])
    assert log["ft_fallback_transitions"][-1] == 2
    assert np.all(np.isfinite(log["u"]))


def test_without_fallback_the_pipeline_holds_the_last_good_sample():
    """A NaN burst without the fallback: the controller's wrench stays finite (the pipeline's
    hold) and the monitor's flags are not logged (NaN)."""
    cfg, sc = _hover("nan", fallback=False)
    log = simulate_batch([cfg], [sc])[0]
    assert np.all(np.isfinite(log["w_ctrl"]))
    assert np.all(np.isnan(log["wrench_fallback"]))
    assert np.all(log["ft_fault"][(log.t > 0.91) & (log.t < 1.89)] == 2.0)


def test_rotor_loss_of_effectiveness_scales_its_thrust():
    """With rotor 0 at 70 %, the thrust the rotors produce is c_f (0.7 W_0^2 + W_1^2 + W_2^2 +
    W_3^2) of the logged rotor speeds; a stuck rotor keeps its speed for the fault."""
    cfg = load_config("paper", ["vehicle.rotors.enabled=true"])
    c_f = cfg.vehicle.rotors.c_f
    loss, stuck = cfg.model_copy(deep=True), cfg.model_copy(deep=True)
    set_path(loss, "vehicle.rotors.faults", [RotorFaultConfig(rotor=0, start_s=0.5,
                                                              duration_s=10.0)])
    set_path(stuck, "vehicle.rotors.faults", [RotorFaultConfig(rotor=0, start_s=0.5,
                                                               duration_s=0.3, stuck=True)])
    sc = [Scenario.hover(c, 1.5, wrenches=c.experiments.hover_push.push) for c in (loss, stuck)]
    ll, ls = simulate_batch([loss, stuck], sc)
    w2 = ll["rotor_speed"] ** 2
    after = ll.t >= 0.5
    e = np.where(after, 0.7, 1.0)
    thrust = c_f * (e * w2[:, 0] + w2[:, 1:].sum(axis=1))
    np.testing.assert_allclose(ll["u_actual"][:, 0], thrust, rtol=1e-12)
    held = (ls.t > 0.5005) & (ls.t < 0.7995)
    frozen = ls["rotor_speed"][held, 0]
    assert np.ptp(frozen) == 0.0
    assert np.ptp(ls["rotor_speed"][held, 1]) > 0.0


def test_removed_ceiling_ends_the_contact():
    """contact.removed_at_s: no contact force from that time on (the built-in model)."""
    from aphi.experiments.ceiling import case_configs, ceiling_scenario

    c = case_configs(load_config("paper"))["big"]
    set_path(c, "contact.removed_at_s", 6.0)
    log = simulate_batch([c], [ceiling_scenario(c)])[0]
    before = (log.t > 5.0) & (log.t < 6.0)
    assert np.all(log["f_normal"][before] > 0.0)
    assert np.all(log["f_normal"][log.t >= 6.0] == 0.0)
    assert not math.isnan(log["p"][-1, 2])


def test_effectiveness_estimation_finds_the_lost_thrust_and_restores_the_hover():
    """Rotor 0 at 70 % from 0.5 s: the estimate converges to 0.7 (the others stay at 1) and
    the vehicle returns to its set point, which it does not without the estimation."""
    from aphi.config.models import RotorFaultConfig as Fault

    runs = []
    for estimate in (True, False):
        c = load_config("paper", ["vehicle.rotors.enabled=true"])
        set_path(c, "actuator_compensation.effectiveness_estimation", estimate)
        set_path(c, "vehicle.rotors.faults", [Fault(rotor=0, start_s=0.5, duration_s=100.0)])
        runs.append(c)
    le, ln = simulate_batch(runs, [Scenario.hover(c, 5.0) for c in runs])
    late = le.t >= 3.0
    np.testing.assert_allclose(le["rotor_effectiveness"][late, 0], 0.7, rtol=0.01)
    np.testing.assert_allclose(le["rotor_effectiveness"][late, 1:], 1.0, rtol=0.01)
    set_point = runs[0].experiments.hover_push.hover_position_world_m
    assert np.linalg.norm(le["p"][-1] - set_point) < 0.01
    assert np.linalg.norm(ln["p"][-1] - set_point) > 0.1
    assert np.all(np.isnan(ln["rotor_effectiveness"]))


def test_effectiveness_estimate_holds_in_contact_and_finds_a_fault_during_the_slide():
    """Ceiling slide (big N, rotor model, F/T wrench): from the first touch to the end of the
    slide every healthy rotor's estimate stays within 3 % of 1, with no fault and with rotor
    0 at 70 % from 6 s; rotor 0's estimate is within 3 % of 0.7 over the slide's last 4 s.
    The observer lags every contact change by 1/K: compared without like filtering the
    healthy estimate fell outside the band at the first touch."""
    from aphi.experiments.ceiling import phases
    from aphi.experiments.faults import fault_cases

    cases = fault_cases(load_config("paper"), "ceiling")
    names = ["none (effectiveness estimation)", "rotor_loss"]
    logs = simulate_batch([cases[n][0] for n in names], [cases[n][1] for n in names])
    end = phases(cases[names[0]][0])["slide_end"]
    for name, log in zip(names, logs, strict=True):
        assert log.status == "ok", name
        touch = log.t[np.nonzero(log["penetration"] > 0.0)[0][0]]
        est = log["rotor_effectiveness"]
        w = (log.t >= touch) & (log.t <= end)
        healthy = [0, 1, 2, 3] if name.startswith("none") else [1, 2, 3]
        assert np.abs(est[w][:, healthy] - 1.0).max() <= 0.03, name
        assert np.mean(log["penetration"][w] > 0.0) > 0.8       # mostly in contact
    late = (logs[1].t >= end - 4.0) & (logs[1].t <= end)
    assert np.abs(logs[1]["rotor_effectiveness"][late, 0] - 0.7).max() <= 0.03


def test_the_allocation_with_the_estimate_keeps_roll_and_pitch_within_the_motor_limits():
    """Rotor 0 at 70 % (and known): allocating a demanding input with A diag(e) gives rotor
    speeds within [omega_min, omega_max] whose delivered wrench A diag(e) Omega^2 has exactly
    the demanded roll and pitch torque (the priority saturation gives up thrust first), where
    clipping rotor 0 alone after a nominal allocation changes roll and pitch."""
    from aphi.control.actuator_compensation import FDI_E, effective_allocation
    from aphi.model.rotors import allocate, rotors_record

    cfg = load_config("paper", ["vehicle.rotors.enabled=true"])
    rot = rotors_record(cfg.vehicle, cfg.actuator_compensation)
    e = np.array([0.7, 1.0, 1.0, 1.0])
    est = np.zeros(64)
    est[FDI_E:FDI_E + 4] = e
    A_eff, A_eff_inv = np.empty((4, 4)), np.empty((4, 4))
    effective_allocation(rot.A_ctrl, rot.A_ctrl_inv, est, A_eff, A_eff_inv)
    np.testing.assert_allclose(A_eff, rot.A_ctrl @ np.diag(e), rtol=1e-15)
    np.testing.assert_allclose(A_eff @ A_eff_inv, np.eye(4), atol=1e-12)
    hover = 4.0 * rot.w2_max * rot.A_ctrl[0, 0] * 0.75       # 75 % of the rotors' full thrust
    u = np.array([hover, 0.15, -0.1, 0.01])
    omega = np.empty(4)
    flag = allocate(A_eff_inv, u, rot.w2_min, rot.w2_max, omega, np.empty((3, 4)))
    assert flag != 0                                         # the input is not feasible
    assert np.all(omega ** 2 <= rot.w2_max * (1 + 1e-12))
    assert np.all(omega ** 2 >= rot.w2_min * (1 - 1e-12))
    delivered = A_eff @ omega ** 2
    np.testing.assert_allclose(delivered[1:3], u[1:3], rtol=1e-9)
    assert delivered[0] < u[0]
    # the nominal allocation, then rotor 0 alone sped up by 1/sqrt(0.7) and clipped
    nominal = np.empty(4)
    allocate(rot.A_ctrl_inv, u, rot.w2_min, rot.w2_max, nominal, np.empty((3, 4)))
    clipped = nominal.copy()
    clipped[0] = min(np.sqrt(rot.w2_max), nominal[0] / np.sqrt(0.7))
    assert np.abs(A_eff @ clipped ** 2 - u)[1:3].max() > 0.01


def test_the_estimate_holds_while_the_controller_uses_the_observers_wrench():
    """With the F/T fallback active the controller's wrench is the Lyapunov observer's, which
    carries the rotors' deficit too: the comparison would cancel it, so the estimate holds
    (its filters run on). Without the hold the same steps move it."""
    from aphi.control.actuator_compensation import (
        FDI_E,
        Residual,
        compensation_record,
        effectiveness_start,
        effectiveness_update,
        new_effectiveness_state,
    )
    from aphi.model.rotors import rotors_record

    cfg = load_config("paper", ["vehicle.rotors.enabled=true",
                                "actuator_compensation.effectiveness_estimation=true"])
    rot = rotors_record(cfg.vehicle, cfg.actuator_compensation)
    comp = compensation_record(cfg)
    omega = np.full(4, 600.0)
    u = rot.A_ctrl @ omega ** 2
    K = np.full(6, 10.0)
    b = np.array([0.0, 0.0, 1.0])
    w_obs = np.array([0.0, 0.0, 0.3 * u[0] / 4, 0.0, 0.0, 0.0])   # a deficit the observer sees
    moved = []
    for hold in (True, False):
        est = new_effectiveness_state(rot.A_ctrl, omega)
        effectiveness_start(est, u, np.zeros(6))
        for _ in range(50):
            effectiveness_update(comp._replace(dt=1e-3), rot, K, est,
                                 Residual(u, w_obs, np.zeros(6), b), hold, np.empty((6, 5)))
        moved.append(float(np.abs(est[FDI_E:FDI_E + 4] - 1.0).max()))
    assert moved[0] == 0.0 and moved[1] > 0.01


def test_the_contact_claim_is_not_tested_when_no_fault_threatens_contact():
    """The fallback's claim needs a fault that breaks contact without it: with every
    no-fallback row keeping contact it is not tested; with one that loses it, it holds or not
    on the fallback's own loss."""
    from aphi.experiments.faults import FT_FAULTS, contact_fallback_claim

    def rows(with_fb: float, without: float) -> dict:
        out = {}
        for k in FT_FAULTS:
            out[f"ft_{k}"] = {"contact_loss_fraction_during_fault": with_fb,
                              "normal_force_error_during_fault_N": 0.01}
            out[f"ft_{k} (no fallback)"] = {"contact_loss_fraction_during_fault": without}
        return out

    assert contact_fallback_claim(rows(0.0, 0.0)).holds is None
    assert contact_fallback_claim(rows(0.0, 0.3)).holds is True
    assert contact_fallback_claim(rows(0.2, 0.3)).holds is False
    assert contact_fallback_claim({}) is None
    claim = contact_fallback_claim(rows(0.0, 0.0))
    assert claim.measured.startswith("not tested: without the fallback the slide kept contact")
