"""The compiled loop's records and state from validated configurations: :func:`build_params`
(one record per component, stacked over the batch) and :func:`build_state` (allocated from
the state's declaration, :class:`~aphi.sim.params.SimState`; only what does not start at zero
is named here). Each configuration is checked first (rates, estimator, actuators)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from aphi._records import allocate, array_fields, stack
from aphi.config.models import AphiConfig
from aphi.control.actuator_compensation import compensation_record, new_effectiveness_state
from aphi.control.idapbc import controller_record
from aphi.control.impedance import I_TANK, IMP_WIDTH, impedance_record
from aphi.control.tracker import tracker_record
from aphi.model.frames import quat_exp, quat_from_euler, quat_mul
from aphi.model.plant import body_record
from aphi.model.rotors import rotors_record, telemetry_record
from aphi.sensing.ft_health import FTH_WIDTH, H_HEALTHY, H_LAST, H_OK, ft_health_record
from aphi.sensing.ft_pipeline import FTP_LAST_CONTACT, FTP_WIDTH, ft_pipeline_record
from aphi.sensing.ft_sensor import ft_sensor_record
from aphi.sensing.imu_mocap import imu_record, mocap_record
from aphi.sensing.noise import N_STREAMS, noise_record, seed_streams
from aphi.sensing.observers import observer_record
from aphi.sensing.ukf import UKF_NE, UKF_NX, UkfParams, ukf_weights
from aphi.sim.contact import contact_record
from aphi.sim.disturbances import schedule_record
from aphi.sim.law_table import law_records
from aphi.sim.params import (
    CONTROL_LAWS,
    NXS,
    WRENCH_SOURCES,
    WS_FT,
    WS_MOMENTUM,
    WS_OBSERVER,
    LoopParams,
    SimParams,
    SimState,
)
from aphi.sim.reference import waypoints_record
from aphi.sim.scenario import Scenario, initial_state


def _uses(cfg: AphiConfig, scenario: Scenario, source: int) -> bool:
    return scenario.sensing == "all" or WRENCH_SOURCES[cfg.sensing.wrench_source] == source


def hover_rotor_speed(cfg: AphiConfig) -> float:
    """``Omega`` (rad/s) at which the four rotors carry the weight."""
    return math.sqrt(cfg.vehicle.m * cfg.vehicle.g / (4.0 * cfg.vehicle.rotors.c_f))


def mocap_latency_steps(cfg: AphiConfig) -> int:
    """The motion-capture latency in whole control periods."""
    return round(cfg.sensing.mocap.latency_s * cfg.rates.control_hz)


def _check_estimator(cfg: AphiConfig) -> None:
    if cfg.sensing.state_source != "estimated":
        return
    mc = cfg.sensing.mocap
    if mc.rate_hz > cfg.rates.control_hz:
        raise ValueError(f"sensing.mocap.rate_hz ({mc.rate_hz}) must not exceed "
                         f"rates.control_hz ({cfg.rates.control_hz}): the filter takes at most "
                         f"one pose per step")


def _ukf_process_noise(cfg: AphiConfig) -> np.ndarray:
    """Diagonal tangent-space process noise per control step (filter's assumption)."""
    imu = cfg.sensing.imu
    dt = 1.0 / cfg.rates.control_hz
    k = cfg.sensing.ukf.imu_noise_scale
    a, gy = k * imu.acc_noise_std_mps2, k * imu.gyro_noise_std_radps
    wa, wg = k * imu.acc_bias_walk_mps2_per_sqrt_s, k * imu.gyro_bias_walk_radps_per_sqrt_s
    return np.repeat([(0.5 * a * dt * dt) ** 2, (a * dt) ** 2, (gy * dt) ** 2, wa * wa * dt,
                      wg * wg * dt], 3)


def _vehicle_records(c: AphiConfig, s: Scenario) -> SimParams:
    """One vehicle's records."""
    sens, tool = c.sensing, c.vehicle.tool
    ukf = UkfParams(_ukf_process_noise(c),
                    sens.ukf.mocap_noise_scale
                    * np.repeat([sens.mocap.position_std_m, sens.mocap.attitude_std_rad], 3),
                    ukf_weights(sens.ukf.alpha, sens.ukf.beta, sens.ukf.kappa),
                    float(c.vehicle.g), 1.0 / c.rates.control_hz)
    return SimParams(
        loop=LoopParams(1.0 / c.rates.control_hz, c.rates.substeps, int(s.log_every),
                        WRENCH_SOURCES[sens.wrench_source],
                        int(sens.state_source == "estimated"), CONTROL_LAWS[c.control.law]),
        body=body_record(c.vehicle),
        ctrl=controller_record(c.vehicle, c.idapbc),
        trk=tracker_record(c.tracker),
        ref=waypoints_record(s.reference, c.tracker.reference_blend_s),
        sched=schedule_record(s.wrenches, tool),
        contact=contact_record(c.contact, s.ceiling, tool.tip_body_m),
        rotors=rotors_record(c.vehicle, c.actuator_compensation),
        telem=telemetry_record(c.vehicle.rotors, c.rates.control_hz),
        comp=compensation_record(c),
        noise=noise_record(sens.noise),
        ft=ft_sensor_record(_uses(c, s, WS_FT), c.rates.physics_hz, sens.ft_sensor, tool),
        ftp=ft_pipeline_record(sens.ft_pipeline, sens.ft_sensor.rate_hz, tool),
        obs=observer_record(_uses(c, s, WS_OBSERVER) or (sens.ft_fallback.enabled
                                                          and _uses(c, s, WS_FT)),
                            _uses(c, s, WS_MOMENTUM)
                            or c.actuator_compensation.effectiveness_estimation,
                            c.vehicle, sens.observer),
        imu=imu_record(sens.imu, c.vehicle.g, 1.0 / c.rates.control_hz),
        mocap=mocap_record(sens.mocap, mocap_latency_steps(c)),
        ukf=ukf,
        imp=impedance_record(c.idapbc, c.vehicle.rotors.enabled),
        fth=ft_health_record(sens),
        laws=law_records(c),
    )


def build_params(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario]) -> SimParams:
    """Batched :class:`SimParams` for vehicles ``cfgs[i]`` running ``scenarios[i]``.

    Parameters
    ----------
    cfgs : sequence of AphiConfig
        One configuration per vehicle.
    scenarios : sequence of Scenario
        One scenario per vehicle (the same length as ``cfgs``).
    """
    if len(cfgs) != len(scenarios) or not cfgs:
        raise ValueError("build_params needs one scenario per config (at least one)")
    for c, s in zip(cfgs, scenarios, strict=True):
        if _uses(c, s, WS_FT):
            c.check_ft_rates()
        _check_estimator(c)
        c.check_actuators()
    per_vehicle = [_vehicle_records(c, s) for c, s in zip(cfgs, scenarios, strict=True)]
    return SimParams(*[stack(list(group)) for group in zip(*per_vehicle, strict=True)])


def initial_estimate(cfg: AphiConfig, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The filter's initial estimate (16,) and covariance (15, 15) for the true plant state
    ``x0`` (12,): the truth plus the configured initial errors, zero biases."""
    u = cfg.sensing.ukf
    xe = np.zeros(UKF_NX)
    xe[0:3] = x0[0:3] + u.initial_position_error_m
    xe[3:6] = x0[3:6] + u.initial_velocity_error_mps
    q0, dq = np.empty(4), np.empty(4)
    quat_from_euler(np.asarray(x0[6:9], dtype=float), q0)
    quat_exp(np.asarray(u.initial_attitude_error_rad, dtype=float), dq)
    quat_mul(q0, dq, xe[6:10])
    std = np.repeat([u.initial_position_std_m, u.initial_velocity_std_mps,
                     u.initial_attitude_std_rad, u.initial_acc_bias_std_mps2,
                     u.initial_gyro_bias_std_radps], 3)
    return xe, np.diag(std ** 2)


def build_state(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario],
                P: SimParams) -> SimState:
    n = len(cfgs)
    x = np.zeros((n, NXS))
    omega = np.zeros((n, 4))
    for i, (c, s) in enumerate(zip(cfgs, scenarios, strict=True)):
        x[i, :12] = initial_state(c, s)
        omega[i] = hover_rotor_speed(c)
        x[i, 15:19] = omega[i]
    ftp = np.zeros((n, FTP_WIDTH))
    ftp[:, FTP_LAST_CONTACT] = -np.inf
    est = [c.sensing.state_source == "estimated" for c in cfgs]
    B, L = delay_lines(cfgs)
    ukf_x = np.zeros((n, B, UKF_NX))
    ukf_P = np.zeros((n, B, UKF_NE, UKF_NE))
    for i, (c, e) in enumerate(zip(cfgs, est, strict=True)):
        if e:
            ukf_x[i, 0], ukf_P[i, 0] = initial_estimate(c, x[i, :12])
    # every other field of the state starts at zero (its shape and dtype: SimState)
    return allocate(
        SimState, n, {"B": B, "L": L, "S": P.ftp.sos.shape[1]},
        x=x, omega_cmd=omega,
        rng=np.stack([seed_streams(c.seed) for c in cfgs]).reshape(n, N_STREAMS),
        ft_bias=np.stack([np.asarray(c.sensing.ft_sensor.offset, dtype=float) for c in cfgs]),
        ftp=ftp,
        imu_bias=np.stack([np.r_[c.sensing.imu.acc_bias_mps2, c.sensing.imu.gyro_bias_radps]
                           for c in cfgs]),
        imu_v_prev=x[:, 3:6].copy(),
        ukf_x=ukf_x, ukf_P=ukf_P, est_nis=np.full(n, np.nan), est_fused_t=np.full(n, -np.inf),
        omega_des=omega.copy(), omega_hat=omega.copy(),
        telem_buf=np.repeat(omega[:, None, :], L, axis=1), telem_meas=omega.copy(),
        rotor_fb=omega.copy(), imp=_impedance_state(cfgs), fth=_ft_health_state(cfgs),
        fdi=np.stack([new_effectiveness_state(P.rotors.A_ctrl[i], omega[i])
                      for i in range(n)]),
        alloc=np.stack([P.rotors.A_ctrl, P.rotors.A_ctrl_inv], axis=1).copy(),
        **_held_parameters(P),
    )


def _held_parameters(P: SimParams) -> dict[str, np.ndarray]:
    """The initial value of each state field that holds parameters (``Field.holds``): the
    parameters' values, stacked along the field's first per-vehicle axis."""
    out = {}
    for name, f in array_fields(SimState).items():
        if f.holds is not None:
            record, fields = f.holds
            out[name] = np.stack([getattr(getattr(P, record), x) for x in fields], axis=1)
    return out


def _ft_health_state(cfgs: Sequence[AphiConfig]) -> np.ndarray:
    """Initial monitor state: healthy (recovered), no streaks."""
    out = np.zeros((len(cfgs), FTH_WIDTH))
    for i, c in enumerate(cfgs):
        out[i, H_HEALTHY] = 1.0
        out[i, H_OK] = c.sensing.ft_fallback.recover_s
        out[i, H_LAST:H_LAST + 6] = np.nan
    return out


def _impedance_state(cfgs: Sequence[AphiConfig]) -> np.ndarray:
    """Initial impedance state: free-flight gains (blend 0), no contact, the tank's level."""
    out = np.zeros((len(cfgs), IMP_WIDTH))
    for i, c in enumerate(cfgs):
        out[i, I_TANK] = c.idapbc.tank.initial_J if c.idapbc.tank.enabled else 0.0
    return out


def delay_lines(cfgs: Sequence[AphiConfig]) -> tuple[int, int]:
    """``(B, L)``: the length of the state estimator's delay line (motion-capture latency in
    control steps, + 2) and of the ESC telemetry's (its delay in control steps, + 1), the
    longest over the batch."""
    B = max([mocap_latency_steps(c) + 2 for c in cfgs
             if c.sensing.state_source == "estimated"], default=1)
    L = max(round(c.vehicle.rotors.telemetry.delay_s * c.rates.control_hz) + 1 for c in cfgs)
    return B, L
