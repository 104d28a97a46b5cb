"""INDI, the second controller (``control.law = "indi"``), against physics: its filter against
the closed-form step response of a second-order system, the synchronization identity on a rigid
body, the loop's eigenvalues (the target's modes plus the filter's, which no input-output test
sees), the commanded inertia realized on roll and pitch as the filter's lag vanishes, and the
configurations it refuses."""

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from aphi import load_config
from aphi.cli import app
from aphi.config import with_stack
from aphi.control.indi import lowpass2_matrices, lowpass2_step
from aphi.experiments.hover_push import case_configs, case_metrics, scenario
from aphi.sim.linearize import closed_loop_eigenvalues
from aphi.sim.simulator import simulate_batch

ZETA = 1.0 / math.sqrt(2.0)


@pytest.mark.parametrize("cutoff_hz", [15.0, 60.0, 240.0])
def test_the_filter_is_the_sampled_second_order_step_response(cutoff_hz):
    """Driven by a unit step, the discrete filter's output and derivative equal the closed-form
    step response of ``w^2 / (s^2 + 2 zeta w s + w^2)`` at every sample, on each axis."""
    dt = 1e-3
    Ad, Bd = lowpass2_matrices(cutoff_hz, ZETA, dt)
    w = 2 * math.pi * cutoff_hz
    wd = w * math.sqrt(1 - ZETA**2)
    y, yd, u = np.zeros(3), np.zeros(3), np.array([1.0, -2.0, 0.5])
    for k in range(1, 200):
        lowpass2_step(Ad, Bd, y, yd, u)
        t = k * dt
        e = math.exp(-ZETA * w * t)
        step = 1 - e * (math.cos(wd * t) + ZETA / math.sqrt(1 - ZETA**2) * math.sin(wd * t))
        slope = e * w**2 / wd * math.sin(wd * t)
        np.testing.assert_allclose(y, u * step, rtol=0, atol=1e-12)
        np.testing.assert_allclose(yd, u * slope, rtol=0, atol=1e-9 * w)


def test_synchronized_filters_see_the_rigid_body_exactly():
    """A body spinning about a principal axis under held torques: ``J (omega_k - omega_(k-1))
    / dt`` equals the torque held over the period, so the two filtered signals INDI compares
    agree to round-off whatever the filter (the synchronization the loop relies on)."""
    dt, J = 1e-3, np.array([0.017, 0.0172, 0.0274])
    rng = np.random.default_rng(1)
    Ad, Bd = lowpass2_matrices(30.0, ZETA, dt)
    a_f, a_d, t_f, t_d = (np.zeros(3) for _ in range(4))
    omega = np.zeros(3)
    for _ in range(300):
        tau = rng.normal(size=3) * 0.05
        # each axis alone (no gyroscopic coupling): the exact solution of J omega_dot = tau
        new = omega + dt * tau / J
        lowpass2_step(Ad, Bd, a_f, a_d, (new - omega) / dt)
        lowpass2_step(Ad, Bd, t_f, t_d, tau)
        omega = new
        np.testing.assert_allclose(J * a_f, t_f, rtol=0, atol=1e-14)


def test_the_loop_is_the_target_plus_the_filters_hidden_modes():
    """Linearized about hover on ideal actuators, the INDI loop's eigenvalues are IDA-PBC's
    (the same target impedance) plus the filter's two poles, once per axis and per filter (the
    rate's and the torque's): modes that cancel from every input-output map, stable here."""
    indi = closed_loop_eigenvalues(load_config("paper", ["control.law=indi"]))
    ida = closed_loop_eigenvalues(load_config("paper"))
    assert indi["stable"]
    Ad, _ = lowpass2_matrices(30.0, ZETA, 1e-3)
    poles = np.linalg.eigvals(Ad)
    mu = indi["mu"][np.abs(indi["mu"]) > 1e-6]
    for p in poles:
        assert np.sum(np.abs(mu - p) < 1e-6) == 6
    rest = np.sort_complex(np.array([m for m in mu if np.min(np.abs(m - poles)) > 1e-6]))
    target = np.sort_complex(ida["mu"][np.abs(ida["mu"]) > 1e-6])
    assert rest.shape == target.shape
    np.testing.assert_allclose(rest, target, rtol=0, atol=1e-9)


def _n_errors(cfg):
    cases = case_configs(cfg)
    logs = simulate_batch(list(cases.values()), [scenario(c) for c in cases.values()])
    out = []
    for c, log in zip(cases.values(), logs, strict=True):
        assert log.status == "ok"
        m = case_metrics(c, log)
        out += [m["identified_N_relative_error"], m["identified_N_roll_relative_error"]]
    return np.array(out)


def test_indi_realizes_the_commanded_inertia_as_its_filter_lag_vanishes():
    """Hover-push, both inertia cases, roll and pitch: the N identified from the logged
    response approaches the commanded one as the filter's cut-off rises (the increment sees the
    external torque through the filter: its lag is the error), within 2 % at 240 Hz."""
    errs = {f: _n_errors(load_config("paper", ["control.law=indi",
                                               f"control.indi.filter_cutoff_hz={f}"]))
            for f in (30.0, 120.0, 240.0)}
    assert np.all(errs[240.0] < 0.02)
    assert np.all(errs[240.0] < errs[120.0]) and np.all(errs[120.0] < errs[30.0])


@pytest.mark.parametrize(("sets", "field"), [
    (["idapbc.tank.enabled=true"], "idapbc.tank.enabled"),
    (["actuator_compensation.method=inverse_model", "vehicle.rotors.enabled=true"],
     "actuator_compensation.method"),
    (["vehicle.rotors.enabled=true", "control.indi.rotor_speed_source=telemetry"],
     "control.indi.rotor_speed_source"),
    (["control.indi.filter_cutoff_hz=600"], "control.indi.filter_cutoff_hz"),
])
def test_what_indi_cannot_fly_is_refused_naming_the_field(sets, field):
    cfg = load_config("paper", ["control.law=indi", *sets])
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        cfg.check_actuators()


def test_the_realistic_stack_sets_no_lag_compensation_under_indi(tmp_path):
    """INDI feeds the delivered torque back itself: the realistic stack leaves its input
    uncompensated, and a compensation you set is refused with the field's name (exit 2)."""
    real = with_stack(load_config("paper", ["control.law=indi"]), "realistic")
    assert real.actuator_compensation.method == "none"
    real.check_actuators()
    assert with_stack(load_config("paper"), "realistic").actuator_compensation.method \
        == "rotor_speed_feedback"
    res = CliRunner().invoke(app, ["run", "hover-push", "--stack", "realistic", "--set",
                                   "control.law=indi", "--set",
                                   "actuator_compensation.method=inverse_model", "--out",
                                   str(tmp_path / "out")])
    assert res.exit_code == 2 and "actuator_compensation.method" in res.output


def test_an_experiment_whose_cases_indi_cannot_fly_is_refused_naming_the_field(tmp_path):
    """The variable-impedance experiment sets the switching schedule in its cases: under INDI
    it is refused before any work with the field's name, not as an unstable loop."""
    from aphi.experiments.registry import UnstableLoopError, prepare_experiment

    cfg = load_config("paper", ["control.law=indi"])
    with pytest.raises(ValueError, match=r"idapbc\.schedule\.mode") as err:
        prepare_experiment("variable-impedance", cfg, tmp_path / "out")
    assert not isinstance(err.value, UnstableLoopError)
    assert not (tmp_path / "out").exists()
