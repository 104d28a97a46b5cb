"""Ideal and realistic flight stacks in the experiments: the estimated state keeps the paper's
hover-push result, the rotor model tends to the ideal loop as the motor lag vanishes, and the
options reach every entry point with clear errors."""

import numpy as np
import pytest
import scipy.stats as st

from aphi import load_config
from aphi.config import with_stack
from aphi.experiments.ceiling import case_configs as ceiling_cases
from aphi.experiments.ceiling import ceiling_scenario
from aphi.experiments.hover_push import case_configs, case_metrics, scenario
from aphi.experiments.registry import compare_stacks, stack_name
from aphi.sim import simulate
from aphi.sim.simulator import simulate_batch


def _hover_push(cfg):
    cases = case_configs(cfg)
    logs = simulate_batch(list(cases.values()), [scenario(c) for c in cases.values()])
    return {name: case_metrics(c, lg) for (name, c), lg in zip(cases.items(), logs, strict=True)}


def test_hover_push_on_the_estimated_state_identifies_the_commanded_inertia():
    """The UKF estimate in place of the true state: the commanded N is still realized within
    2 % (the ideal claim's tolerance), the small-N case still settles first, and the estimate
    is good to a millimetre and a milliradian."""
    ideal = _hover_push(load_config("paper"))
    est = _hover_push(load_config("paper", ["sensing.state_source=estimated"]))
    for case in ("small", "big"):
        assert est[case]["identified_N_relative_error"] < 0.02
        assert abs(est[case]["settling_time_s"] - ideal[case]["settling_time_s"]) < 0.2
        assert est[case]["estimate_position_rmse_m"] < 1e-3
        assert est[case]["estimate_attitude_rmse_rad"] < 1e-3
        assert "rotor_saturation_fraction" not in est[case]
    assert est["small"]["settling_time_s"] < est["big"]["settling_time_s"]


def test_rotor_model_tends_to_the_ideal_loop_as_the_motor_lag_vanishes():
    """With 2 ms motors the identified inertia is within 3 % and the settling times match the
    ideal actuator; with the 30 ms preset the lag shows as > 10 % less apparent inertia."""
    ideal = _hover_push(load_config("paper"))
    fast = _hover_push(load_config("paper", ["vehicle.rotors.enabled=true",
                                             "vehicle.rotors.tau_motor_s=0.002"]))
    slow = _hover_push(load_config("paper", ["vehicle.rotors.enabled=true"]))
    for case in ("small", "big"):
        assert fast[case]["identified_N_relative_error"] < 0.03
        assert abs(fast[case]["settling_time_s"] - ideal[case]["settling_time_s"]) < 0.1
        assert slow[case]["identified_N"] < 0.9 * ideal[case]["N"][1][1]
        assert 0.0 <= fast[case]["rotor_saturation_fraction"] < 0.05


def test_stack_options_and_errors():
    cfg = load_config("paper")
    real = with_stack(cfg, "realistic")
    assert real.vehicle.rotors.enabled and real.sensing.state_source == "estimated"
    assert not cfg.vehicle.rotors.enabled                  # the input is not modified
    assert stack_name(cfg) == "ideal" and stack_name(real) == "realistic"
    with pytest.raises(ValueError, match="stack must be one of"):
        with_stack(cfg, "fancy")
    rows = compare_stacks({"small": {"a": 1.0}, "scan": [1]}, {"small": {"a": 2.0, "b": 3.0}},
                          ("a", "b"))
    assert rows == [{"case": "small", "metric": "a", "ideal": 1.0, "realistic": 2.0},
                    {"case": "small", "metric": "b", "ideal": "n/a", "realistic": 3.0}]


def test_mujoco_backend_runs_the_realistic_stack_through_the_shared_control_step():
    """MuJoCo physics with the rotor model and the UKF: the same compiled control step as the
    built-in loop; the estimate tracks MuJoCo's state and the motors follow their commands."""
    pytest.importorskip("mujoco")
    from aphi.sim.mujoco_backend import simulate_mujoco

    c = with_stack(ceiling_cases(load_config("paper"))["big"], "realistic")
    sc = ceiling_scenario(c)
    sc.duration_s = 6.0
    log = simulate_mujoco(c, sc)
    assert log.t[-1] == pytest.approx(6.0)
    err = np.linalg.norm(log["q_meas"][:, :3] - log["p"], axis=1)
    assert err[log.t > 0.5].max() < 2e-3
    assert np.isfinite(log["est_nees"]).all()
    # before the tool touches the ceiling the rotors alone carry and accelerate the vehicle:
    # over that window m (v_z(t1) - v_z(t0)) = sum (m g - f b_z) dt (impulse balance, NED),
    # with the thrust f = c_f sum Omega^2 of the logged rotor speeds
    touch = int(np.nonzero(log["penetration"] > 0)[0][0])
    w = slice(100, touch)
    rot = c.vehicle.rotors
    f = rot.c_f * (log["rotor_speed"][w] ** 2).sum(axis=1)
    eta = log["eta"][w]
    b_z = np.cos(eta[:, 0]) * np.cos(eta[:, 1])
    dt = float(log.t[1] - log.t[0])
    m, g = c.vehicle.m, c.vehicle.g
    dv = log["v"][touch, 2] - log["v"][100, 2]
    np.testing.assert_allclose(np.sum(m * g - f * b_z) * dt, m * dv, atol=2e-3 * m * g
                               * (touch - 100) * dt)
    # the rotors produce what was commanded, within their lag
    np.testing.assert_allclose(log["u_actual"][-1000:, 0].mean(), log["u"][-1000:, 0].mean(),
                               rtol=0.01)


def test_ceiling_contact_runs_on_the_realistic_stack():
    """The contact task on rotors + UKF: the estimate stays good in contact, and the filter
    stays consistent there: the NEES of each instant in contact (chi-square, 15 dof, for a
    consistent filter) lies inside its two-sided 95 % band at nearly 95 % of the instants
    (0.90 allows for their serial correlation)."""
    c = with_stack(ceiling_cases(load_config("paper"))["big"], "realistic")
    sc = ceiling_scenario(c)
    sc.duration_s = 12.0
    log = simulate(c, sc)
    contact = log["penetration"] > 0
    assert contact.mean() > 0.2
    err = np.linalg.norm(log["q_meas"][:, :3] - log["p"], axis=1)
    assert err[contact].max() < 2e-3
    lo, hi = st.chi2.ppf([0.025, 0.975], 15)
    nees = log["est_nees"][contact]
    assert np.mean((nees > lo) & (nees < hi)) > 0.90, np.mean((nees > lo) & (nees < hi))
