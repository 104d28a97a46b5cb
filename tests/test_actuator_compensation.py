"""Actuator-aware IDA-PBC: the compensated closed loop on first-order motors against the 1-DOF
closed form, the energy bookkeeping of the actuator port, telemetry, and 'none' untouched."""

import numpy as np
import pytest

from aphi import load_config
from aphi.control.lag_analysis import (
    PitchModel,
    apparent_inertia_damping,
    dynamic_stiffness,
    identify,
    simulate_pitch,
    state_matrix,
)
from aphi.experiments import hover_push
from aphi.experiments.metrics import energy_balance, identify_axis
from aphi.sim import SimulationError, simulate
from aphi.sim.simulator import simulate_batch

J, D, K = 0.0172, 0.15, 2.0
TORQUE = -0.4242             # N m, pitch: the half-sine of hover-push as a pure body torque
PURE_TORQUE_PUSH = ("experiments.hover_push.push=[{profile='half_sine', start_s=1.0, "
                    f"duration_s=0.3, torque_body_Nm=[0.0, {TORQUE}, 0.0], point='com'}}]")
NO_POSITION_LOOP = ["tracker.K_p_pos=[0, 0, 9]", "tracker.K_d_pos=[0, 0, 6]"]


def _one_dof_identified(N, T, method, duration=10.0):
    t = np.arange(0.0, duration, 1e-3)

    def te(x):
        return TORQUE * np.sin(np.pi * (x - 1.0) / 0.3) if 1.0 <= x < 1.3 else 0.0

    def ted(x):
        return TORQUE * np.pi / 0.3 * np.cos(np.pi * (x - 1.0) / 0.3) if 1.0 <= x < 1.3 \
            else 0.0

    y = simulate_pitch(PitchModel(J, N, D, K, T, method), t, te, ted)
    k = t >= 0.8
    return identify(t[k], y[k, 0], y[k, 1], np.array([te(x) for x in t[k]]))[0]


def test_one_dof_closed_form():
    """Z(s) = tau_e / theta: the lag's expansion K + (D - K a) s + (N - D a + K a^2) s^2,
    and both compensations give back K + D s + N s^2 exactly when tau_hat = T."""
    for N in (0.008, 0.03):
        m = PitchModel(J, N, D, K, 0.03)
        n_app, d_app = apparent_inertia_damping(m)
        for w in (1e-3, 2e-3):                      # fit the expansion at low frequency
            z = dynamic_stiffness(m, 1j * w)
            assert z.real == pytest.approx(K - n_app * w * w, rel=1e-9)
            assert z.imag / w == pytest.approx(d_app, rel=1e-5)
        for method in ("inverse_model", "rotor_speed_feedback"):
            for w in (1.0, 10.0, 100.0):
                z = dynamic_stiffness(PitchModel(J, N, D, K, 0.03, method), 1j * w)
                assert z == pytest.approx(K - N * w * w + 1j * D * w, rel=1e-12)
    # the paper's numbers: with big N the 30 ms lag leaves 30 % of the damping, 50 ms none
    assert apparent_inertia_damping(PitchModel(J, 0.03, D, K, 0.03))[1] / D == pytest.approx(
        0.302, abs=1e-3)
    assert apparent_inertia_damping(PitchModel(J, 0.03, D, K, 0.05))[1] < 0.0
    # the 1-DOF model solved in time and identified as a flight log is the target's N
    assert _one_dof_identified(0.03, 0.03, "inverse_model") == pytest.approx(0.03, rel=1e-3)


@pytest.mark.parametrize("tau", [0.01, 0.03])
def test_full_simulation_matches_the_one_dof_model(tau):
    """The whole vehicle on first-order motors (true state, a pure pitch torque, no
    horizontal position loop) is identified like the 1-DOF model predicts, to about one
    percentage point (what the 1-DOF model leaves out: the zero-order hold, roll, thrust);
    with either compensation the commanded N comes back within 1 %."""
    cfgs = []
    for method in ("none", "inverse_model", "rotor_speed_feedback"):
        base = load_config("paper", ["vehicle.rotors.enabled=true",
                                     f"vehicle.rotors.tau_motor_s={tau}",
                                     f"actuator_compensation.method={method}",
                                     PURE_TORQUE_PUSH, *NO_POSITION_LOOP])
        cfgs += list(hover_push.case_configs(base).values())
    logs = simulate_batch(cfgs, [hover_push.scenario(c) for c in cfgs])
    for j, (c, log) in enumerate(zip(cfgs, logs, strict=True)):
        n = float(c.idapbc.N[1, 1])
        got = identify_axis(log, 1, 0.8, float(log.t[-1])).N
        if j < 2:                                     # none: the lag costs what it predicts
            pred = _one_dof_identified(n, tau, "none")
            assert abs(got - pred) / n < 0.012, (n, got, pred)
            assert abs(pred - n) / n > 0.05          # and that is a real loss
        else:
            assert abs(got - n) / n < 0.01, (c.actuator_compensation.method, n, got)


def test_rotor_speed_feedback_on_its_model_is_the_inverse_model():
    """With the controller's motor model as the source and k = 1 / tau_hat the feedback law
    is algebraically the inverse model (the module docstring): the runs agree to round-off."""
    logs = []
    for method in ("inverse_model", "rotor_speed_feedback"):
        cfg = load_config("paper", ["vehicle.rotors.enabled=true",
                                    "experiments.hover_push.duration_s=3",
                                    f"actuator_compensation.method={method}",
                                    "actuator_compensation.feedback_gain_per_s=33.333333333333336"])
        c = hover_push.case_configs(cfg)["big"]
        logs.append(simulate(c, hover_push.scenario(c)))
    np.testing.assert_allclose(logs[0]["eta"], logs[1]["eta"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(logs[0]["omega_cmd"], logs[1]["omega_cmd"], rtol=1e-10)


def test_the_actuator_port_explains_the_energy_residual():
    """Without compensation the rotors do not produce the IDA-PBC input and the balance of
    Proposition 2 is off by about 15 %; booking the actuator port (u_a - u) closes it to the
    zero-order hold's level, so the bookkeeping is right and the gap is the actuators'."""
    cfg = load_config("paper", ["vehicle.rotors.enabled=true",
                                "experiments.hover_push.duration_s=6"])
    c = hover_push.case_configs(cfg)["big"]
    e = energy_balance(simulate(c, hover_push.scenario(c)))
    assert e["residual_relative"] > 0.05
    assert e["residual_with_actuator_port_relative"] < 3e-3
    cfg = load_config("paper", ["vehicle.rotors.enabled=true",
                                "experiments.hover_push.duration_s=6",
                                "actuator_compensation.method=rotor_speed_feedback"])
    c = hover_push.case_configs(cfg)["big"]
    assert energy_balance(simulate(c, hover_push.scenario(c)))["residual_relative"] < 0.02
    ideal = hover_push.case_configs(load_config("paper", ["experiments.hover_push.duration_s=6"]))
    log = simulate(ideal["big"], hover_push.scenario(ideal["big"]))
    assert np.all(log["E_act"] == 0.0) and "actuator_port_J" not in energy_balance(log)


def test_telemetry_is_the_delayed_noisy_rotor_speed_at_its_rate():
    cfg = load_config("paper", [
        "vehicle.rotors.enabled=true", "experiments.hover_push.duration_s=2",
        "vehicle.rotors.telemetry.enabled=true", "vehicle.rotors.telemetry.rate_hz=250",
        "vehicle.rotors.telemetry.delay_s=0.003", "vehicle.rotors.telemetry.noise_std_radps=2",
        "actuator_compensation.method=rotor_speed_feedback",
        "actuator_compensation.rotor_speed_source=telemetry"])
    c = hover_push.case_configs(cfg)["small"]
    log = simulate(c, hover_push.scenario(c))
    fb, true = log["rotor_speed_fb"], log["rotor_speed"]
    # held between samples (every 4 control steps) ...
    k = np.arange(8, len(log) - 4)
    changes = np.nonzero(np.any(np.diff(fb[k], axis=0) != 0.0, axis=1))[0] + k[0] + 1
    assert np.all(changes % 4 == 0)
    # ... and a sample taken at step j reads the rotors 3 steps earlier, plus the noise
    j = changes[changes < len(log) - 1]
    err = fb[j] - true[j - 3]
    assert abs(err.mean()) < 0.1 and err.std() == pytest.approx(2.0, rel=4 / np.sqrt(2 * err.size))


def test_none_ignores_the_compensation_settings_and_a_runaway_command_stops_the_run():
    base = ["vehicle.rotors.enabled=true", "experiments.hover_push.duration_s=2"]
    a = hover_push.case_configs(load_config("paper", base))["big"]
    b = hover_push.case_configs(load_config("paper", [
        *base, "actuator_compensation.tau_up_s=0.01", "actuator_compensation.tau_down_s=0.05",
        "actuator_compensation.feedback_gain_per_s=10",
        "actuator_compensation.wrench_derivative_time_constant_s=0.1",
        "vehicle.rotors.telemetry.enabled=true"]))["big"]
    la, lb = simulate(a, hover_push.scenario(a)), simulate(b, hover_push.scenario(b))
    for name in ("eta", "p", "u", "rotor_speed", "omega_cmd", "H_d"):
        np.testing.assert_array_equal(la[name], lb[name])
    assert np.all(np.isnan(la["rotor_speed_fb"]))
    # a compensated command that is not finite stops the vehicle; nothing non-finite is applied
    c = hover_push.case_configs(load_config("paper", [
        *base, "actuator_compensation.method=rotor_speed_feedback",
        "actuator_compensation.feedback_gain_per_s=1e308"]))["big"]
    with pytest.raises(SimulationError, match="non-finite") as info:
        simulate(c, hover_push.scenario(c))
    log = info.value.log
    assert log is not None and np.all(np.isfinite(log["u_actual"]))


# ---------------------------------------------------------------------------------------
# internal stability (issue 21): modes, not transfer functions


@pytest.mark.parametrize("N,T", [(0.004, 0.03), (0.004, 0.06), (0.008, 0.06), (0.03, 0.03),
                                 (0.03, 0.06)])
def test_the_transfer_function_hides_the_pole_of_the_target_derivative(N, T):
    """1-DOF state space against closed forms: with the derivative along the target (28) the
    torque error has the mode D/N - 1/T, unstable whenever T > N/D, and the transfer function
    still equals the target (a cancelled pole); along the predicted actual motion the modes
    are the target's two and -1/T twice (the torque error and the motor model's error)."""
    target_poles = np.roots([N, D, K])
    for method in ("inverse_model", "rotor_speed_feedback"):
        m = PitchModel(J, N, D, K, T, method, k=1.0 / T)
        for w in (1.0, 10.0):
            assert dynamic_stiffness(m, 1j * w) == pytest.approx(K - N * w * w + 1j * D * w,
                                                               rel=1e-12)
        old = np.sort_complex(np.linalg.eigvals(state_matrix(m, "target")))
        new = np.sort_complex(np.linalg.eigvals(state_matrix(m, "predicted")))
        assert np.min(np.abs(old - (D / N - 1.0 / T))) < 1e-9 * (1 + abs(D / N))
        expected = np.sort_complex(np.r_[target_poles, -1.0 / T, -1.0 / T])
        # -1/T is a double eigenvalue (a Jordan block): computed to about sqrt(eps) relative
        np.testing.assert_allclose(new, expected, rtol=1e-6, atol=1e-6 / T)
        assert np.all(new.real < 0)
        assert (old.real.max() > 0) == (T > N / D)


def _stack(N: float, T: float, method: str, *extra: str):
    from aphi.config import with_stack

    return with_stack(load_config("paper", [f"idapbc.N=[{N}, {N}, 0.0274]",
                                            f"vehicle.rotors.tau_motor_s={T}",
                                            f"actuator_compensation.method={method}",
                                            *extra]), "realistic")


@pytest.mark.parametrize("method", ["inverse_model", "rotor_speed_feedback"])
@pytest.mark.parametrize("N", [0.004, 0.03])
@pytest.mark.parametrize("T", [0.03, 0.04, 0.06])
def test_the_whole_loop_is_internally_stable_about_hover(method, N, T):
    """The compiled loop itself (plant, four rotors with their limits, the controller's motor
    model, the wrench slope's filter, the tracker's integral; every axis), linearized over one
    control period about hover: every eigenvalue inside the unit circle, and among them the
    decay of the motor model's error, exp(-dt/T)."""
    from aphi.sim.linearize import closed_loop_eigenvalues

    r = closed_loop_eigenvalues(_stack(N, T, method))
    assert r["spectral_radius"] < 1.0, (method, N, T, r["rate"][:4], r["worst"])
    rates = r["rate"][np.isfinite(r["rate"])]
    assert np.min(np.abs(rates - (-1.0 / T))) < 0.02 / T


def test_the_linearized_batch_is_each_perturbation_advanced_alone():
    """loop_jacobian advances every perturbed copy of the state in one batch: a column is
    exactly the central difference of the loop advanced one vehicle at a time."""
    from aphi.config.explicit import set_path
    from aphi.sim.linearize import _index, loop_jacobian
    from aphi.sim.loop import advance
    from aphi.sim.simulator import LOG_WIDTH, Scenario, build_params, build_state

    # (the ESC telemetry's delay line in the loop: a field with two indices per vehicle)
    cfg = _stack(0.03, 0.04, "rotor_speed_feedback", "actuator_compensation.rotor_speed_source"
                 "=telemetry", "vehicle.rotors.telemetry.enabled=true",
                 "vehicle.rotors.telemetry.delay_s=0.003")
    J, names, dt = loop_jacobian(cfg, settle_s=1.0)
    set_path(cfg, "sensing.state_source", "true")          # as loop_jacobian linearizes it
    sc = Scenario.hover(cfg, 1.0 + 10 * dt)
    sc.log_every = 10**9
    P = build_params([cfg], [sc])
    S = build_state([cfg], [sc], P)
    log = np.zeros((1, 0, LOG_WIDTH))
    k0 = round(1.0 * cfg.rates.control_hz)
    advance(P, S, k0, log)
    idx = _index(S, True)
    every = [f"{f}{list(i[1:])}" for f, i in idx]
    for name in ("x[2]", "x[16]", "omega_hat[1]", "w_rate[4]", "telem_buf[1, 2]"):
        f, i = idx[every.index(name)]
        z = float(getattr(S, f)[i])
        h = 1e-6 * max(1.0, abs(z))
        ends = []
        for sign in (1.0, -1.0):
            S1 = type(S)(*[a.copy() for a in S])
            getattr(S1, f)[i] = z + sign * h
            advance(P, S1, k0 + 1, log)
            ends.append(np.array([getattr(S1, g)[j] for g, j in idx]))
        col = (ends[0] - ends[1]) / (2.0 * h)
        keep = [every.index(n) for n in names]
        np.testing.assert_array_equal(J[:, names.index(name)], col[keep], err_msg=name)


def test_the_linearization_sees_an_unstable_loop():
    """Without compensation a big N on 60 ms motors limit-cycles (docs): the linearized loop
    has a mode outside the unit circle, an oscillation near the pitch loop's frequency."""
    from aphi.sim.linearize import closed_loop_eigenvalues

    r = closed_loop_eigenvalues(_stack(0.03, 0.06, "none"))
    assert r["spectral_radius"] > 1.0
    assert r["rate"][0].real > 0 and 2.0 < abs(r["rate"][0].imag) < 20.0


def test_no_one_step_spike_at_the_corners_of_the_reference():
    """A waypoint reference with corners on the rotors with the compensation. With blended
    corners (a velocity-continuous reference) the compensated command's largest one-step
    jump at a corner is within 3x the largest of its neighbours'. With sharp corners the law
    itself steps there (the velocity jumps); the derivative follows the segment the
    reference goes on, so the inverse model's lead adds no spike to that step."""
    from aphi.sim import Scenario

    ref = np.array([[0.0, 0.0, 0.0, -1.0], [1.0, 0.0, 0.0, -1.0], [2.0, 0.2, 0.1, -1.0],
                    [3.0, 0.2, 0.1, -1.0]])

    def jumps(log, corner):
        cmd = log["omega_cmd"]
        jump = np.abs(np.diff(cmd, axis=0)).max(axis=1)          # jump[k]: k -> k + 1
        k = int(np.argmin(np.abs(log.t[1:] - corner)))
        return jump[k - 2: k + 3].max(), np.r_[jump[k - 40: k - 3], jump[k + 3: k + 40]].max()

    for method in ("inverse_model", "rotor_speed_feedback"):
        cfg = load_config("paper", ["vehicle.rotors.enabled=true", "tracker.reference_blend_s=0.2",
                                    f"actuator_compensation.method={method}"])
        log = simulate(cfg, Scenario(ref, 3.0))
        for corner in (1.0, 2.0):
            at, around = jumps(log, corner)
            assert at <= 3.0 * around, (method, corner, at, around)
    cfg = load_config("paper", ["vehicle.rotors.enabled=true",
                                "actuator_compensation.method=inverse_model"])
    log = simulate(cfg, Scenario(ref, 3.0))
    lead = log["omega_cmd"] - log["omega_des"]
    law = np.abs(np.diff(log["omega_des"], axis=0)).max(axis=1)
    for corner in (1.0, 2.0):
        k = int(np.argmin(np.abs(log.t[1:] - corner)))
        step = law[k - 2: k + 3].max()
        assert step > 5.0                                         # the law steps here ...
        assert np.abs(np.diff(lead, axis=0))[k - 2: k + 3].max() < 0.1 * step   # ... alone


def test_the_corner_metric_sees_a_step_and_not_a_smooth_command():
    """corner_jump_ratio on a made-up log at 1 kHz: a rotor command rising 1 rad/s per step
    with a 30 rad/s step at a corner gives 31 / 1; the same without the step 1; a corner
    outside the log is skipped (None when none is inside)."""
    from aphi.experiments.metrics import corner_jump_ratio
    from aphi.sim.log import SimLog
    from aphi.sim.loop import LOG_FIELDS, LOG_WIDTH

    t = np.arange(0.0, 1.0, 1e-3)
    data = np.zeros((t.size, LOG_WIDTH))
    data[:, 0] = t
    col = 0
    for name, width in LOG_FIELDS:
        if name == "omega_cmd":
            break
        col += width
    ramp = 500.0 + np.arange(t.size, dtype=float)
    for r in range(4):
        data[:, col + r] = ramp + 30.0 * (t >= 0.5)
    np.testing.assert_allclose(corner_jump_ratio(SimLog(data), [0.5, 5.0]), 31.0, rtol=1e-9)
    data[:, col:col + 4] = ramp[:, None]
    np.testing.assert_allclose(corner_jump_ratio(SimLog(data), [0.5]), 1.0, rtol=1e-9)
    assert corner_jump_ratio(SimLog(data), [5.0]) is None
