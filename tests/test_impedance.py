"""Variable impedance and the energy tank (aphi.control.impedance), against the physics:
the switching work recomputed from the logged motion and gains, the gains against Remark 1
from the config model, the extended energy balance, and the tank's limit."""

from __future__ import annotations

import numpy as np
import pytest

from aphi import load_config
from aphi.config.explicit import set_path
from aphi.config.models import IdaPbcConfig
from aphi.experiments.metrics import energy_balance
from aphi.sim import Scenario, simulate_batch

N_CONTACT = np.diag([0.03, 0.03, 0.0274])


def _switched(tank: dict | None = None):
    cfg = load_config("paper")
    set_path(cfg, "sensing.wrench_source", "true")
    set_path(cfg, "idapbc.schedule.N_contact", N_CONTACT)
    set_path(cfg, "idapbc.schedule.contact_on_N", 1.0)
    set_path(cfg, "idapbc.schedule.contact_off_N", 0.5)
    set_path(cfg, "idapbc.schedule.ramp_s", 0.05)
    set_path(cfg, "idapbc.schedule.mode", "contact")
    if tank is not None:
        set_path(cfg, "idapbc.tank", cfg.idapbc.tank.model_copy(update={"enabled": True,
                                                                         **tank}))
    return cfg


def _run(*cfgs):
    """The hover-push (3 N at the tool tip from 1 s, 0.3 s) for 3 s: the push is the
    'contact' that switches the gains up while the vehicle rotates, and back after it."""
    return simulate_batch(list(cfgs), [Scenario.hover(c, 3.0, wrenches=c.experiments.hover_push
                                                      .push) for c in cfgs])


def test_switching_work_is_the_kinetic_energy_change_of_the_logged_gains():
    """W_switch = sum_k 1/2 eta_dot_k^T (N_k - N_k-1) eta_dot_k from the logged Euler rates
    and N (diagonal), and the gains go up during the push and back after it."""
    log = _run(_switched())[0]
    N = log["N_diag"]
    eta_dot = log["eta_dot"]
    dN = np.diff(N, axis=0)
    w = np.concatenate([[0.0], np.cumsum(0.5 * np.sum(dN * eta_dot[1:] ** 2, axis=1))])
    np.testing.assert_allclose(log["W_switch"], w, rtol=1e-9, atol=1e-15)
    assert log["W_switch"][-1] != 0.0
    assert N[:, 1].max() == pytest.approx(0.03, rel=1e-12)        # fully switched
    assert N[-1, 1] == pytest.approx(0.008, rel=1e-12)             # and back
    push = (log.t > 1.05) & (log.t < 1.25)
    assert np.all(log["contact_detected"][push] == 1.0)


def test_switched_gains_are_remark_1_of_the_blend():
    """The controller's gains mid-blend: K_R = N^-1 (K_bar_R - k_d N) N^-1 of the config
    model at the same N (numpy), from the compiled blend."""
    from aphi.control.impedance import blend_gains, impedance_record

    cfg = _switched()
    imp = impedance_record(cfg.idapbc)
    N, N_inv, Kb, K_R = (np.empty((3, 3)) for _ in range(4))
    for s in (0.0, 0.3, 1.0):
        blend_gains(imp, s, N, N_inv, Kb, K_R, np.empty((3, 3)))
        ref = IdaPbcConfig(N=(1 - s) * np.diag([0.008, 0.008, 0.0274]) + s * N_CONTACT)
        np.testing.assert_allclose(N, ref.N, rtol=1e-14)
        np.testing.assert_allclose(N_inv, np.linalg.inv(ref.N), rtol=1e-12)
        np.testing.assert_allclose(K_R, ref.K_R, rtol=1e-10)


def test_energy_balance_closes_with_the_switching_booked_and_with_the_tank():
    """Proposition 2 with W_switch as a port closes to its fixed-gain level; without booking
    it the switching shows; H_d + T closes to the same residual."""
    fixed = load_config("paper")
    set_path(fixed, "sensing.wrench_source", "true")
    lf, ls, lt = _run(fixed, _switched(), _switched({"initial_J": 0.1}))
    ef, es, et = energy_balance(lf), energy_balance(ls), energy_balance(lt)
    assert es["residual_with_switching_relative"] <= max(2e-3, 2 * ef["residual_relative"])
    assert es["residual_relative"] > 3 * es["residual_with_switching_relative"]
    assert et["extended_residual_relative"] == pytest.approx(
        es["residual_with_switching_relative"], rel=0.05)
    tank = et["tank"]
    assert tank["paid_J"] - tank["refunded_J"] == pytest.approx(es["switching_work_J"],
                                                                rel=1e-6)


def test_an_empty_tank_keeps_the_gains_fixed():
    """A tank at its minimum that harvests nothing cannot pay any increase of H_d: the gains
    never move up, and the flight is the fixed-gain flight, step for step."""
    fixed = load_config("paper")
    set_path(fixed, "sensing.wrench_source", "true")
    empty = _switched({"initial_J": 0.001, "min_level_J": 0.001, "harvest_fraction": 0.0})
    lf, le = _run(fixed, empty)
    assert np.all(le["impedance_blend"] == 0.0)
    assert np.any(le["contact_detected"] == 1.0)
    np.testing.assert_array_equal(le["eta"], lf["eta"])
    assert np.all(le["tank_J"] >= 0.001)


def test_a_low_tank_pays_no_more_than_it_holds():
    """A small tank without harvest: it never goes below its minimum and pays at most its
    budget plus what switching back refunded, so the switching is slowed."""
    low = _switched({"initial_J": 0.0012, "min_level_J": 0.001, "harvest_fraction": 0.0})
    free = _switched()
    ll, lf = _run(low, free)
    assert ll["tank_J"].min() >= 0.001 - 1e-15
    assert ll["tank_paid_J"][-1] <= 0.0002 + ll["tank_refunded_J"][-1] + 1e-15
    assert ll["W_switch"][-1] < lf["W_switch"][-1]


@pytest.fixture(scope="module")
def rotor_tank_runs():
    """Hover-push switched by the push on the rotor model without compensation (a large
    actuator port), with the experiment's tank and with a starved one."""
    from aphi.experiments.variable_impedance import hover_push_case

    cfg = load_config("paper")
    cases = [hover_push_case(cfg, "none", starved) for starved in (False, True)]
    return cases, simulate_batch([c for c, _ in cases], [s for _, s in cases])


def test_the_tank_meters_the_actuator_port_the_plant_integrates(rotor_tank_runs):
    """The port's work the controller metered (its motor model, once per control period,
    paid + unpaid - refunded) against the port the physics integrates from the true rotor
    speeds at the physics rate (E_act): within 1 % of it, and the tank's books close
    (level = initial + harvested - paid - unpaid-free payments + refunds - spilled)."""
    (cases, logs) = rotor_tank_runs
    for (cfg, _), log in zip(cases, logs, strict=True):
        assert log.status == "ok"
        e_act = log["E_act"][-1]
        metered = (log["tank_actuator_paid_J"][-1] + log["tank_actuator_unpaid_J"][-1]
                   - log["tank_actuator_refunded_J"][-1])
        assert abs(e_act) > 0.1                         # a port worth metering
        assert abs(metered - e_act) <= 0.01 * abs(e_act)
        tank = cfg.idapbc.tank
        books = (tank.initial_J + log["tank_harvested_J"] - log["tank_paid_J"]
                 + log["tank_refunded_J"] - log["tank_actuator_paid_J"]
                 + log["tank_actuator_refunded_J"] - log["tank_spilled_J"])
        np.testing.assert_allclose(log["tank_J"], books, rtol=0, atol=1e-12)
        assert log["tank_J"].min() >= tank.min_level_J - 1e-12


def test_with_the_unpaid_work_booked_the_extended_balance_closes_on_the_rotor_model(
        rotor_tank_runs):
    """H_d + T changes by the ports' work: with the actuator port metered and paid the
    extended residual is small where Proposition 2 alone is not; a starved tank cannot pay
    (unpaid > 0) and its extended residual closes only once the unpaid work is booked."""
    (_, logs) = rotor_tank_runs
    full, starved = (energy_balance(log) for log in logs)
    assert full["tank"]["actuator_unpaid_J"] == 0.0
    assert full["residual_relative"] > 0.05
    assert full["extended_residual_relative"] < 0.01
    assert starved["tank"]["actuator_unpaid_J"] > 0.1
    assert starved["extended_residual_relative"] > 0.05
    assert starved["extended_residual_with_unpaid_relative"] < 0.01


def _arrays(rec):
    """Every array of a record of records (SimParams, its laws' records)."""
    for a in rec:
        if hasattr(a, "_fields"):
            yield from _arrays(a)
        else:
            yield a


def test_the_schedule_writes_the_state_not_the_parameters():
    """The blended gains live in the state (SimState.gains): after a run that switched them
    up and back, every parameter array is bitwise what was built, and the state's gains are
    the free-flight ones again (the blend came back to 0)."""
    from aphi.sim.loop import LOG_WIDTH, advance
    from aphi.sim.simulator import build_params, build_state

    cfg = _switched()
    scen = Scenario.hover(cfg, 3.0, wrenches=cfg.experiments.hover_push.push)
    P = build_params([cfg], [scen])
    before = [np.array(a, copy=True) for a in _arrays(P)]
    S = build_state([cfg], [scen], P)
    n = round(3.0 * cfg.rates.control_hz)
    log = np.zeros((1, n, LOG_WIDTH))
    advance(P, S, round(1.2 * cfg.rates.control_hz), log)      # mid-push: switched up
    assert S.gains[0, 0, 1, 1] == pytest.approx(0.03, rel=1e-12)
    advance(P, S, n, log)
    for a, b in zip(before, _arrays(P), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(S.gains[0, 0], P.ctrl.N[0])
