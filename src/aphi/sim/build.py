"""The compiled loop's records and state from validated configurations: :func:`build_params`
(one record per component, stacked over the batch) and :func:`build_state` (allocated from
the state's declaration, :class:`~aphi.sim.params.SimState`; only what does not start at zero
is named here). Each configuration is checked first (rates, estimator, actuators)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from aphi._records import allocate, array_fields, from_config, stack
from aphi.config.models import AphiConfig
from aphi.control.actuator_compensation import new_effectiveness_state
from aphi.control.impedance import I_TANK, IMP_WIDTH
from aphi.model.frames import quat_exp, quat_from_euler, quat_mul
from aphi.sensing.ft_health import FTH_WIDTH, H_HEALTHY, H_LAST, H_OK
from aphi.sensing.ft_pipeline import FTP_LAST_CONTACT, FTP_WIDTH
from aphi.sensing.imu_mocap import mocap_latency_steps
from aphi.sensing.noise import N_STREAMS, seed_streams
from aphi.sensing.ukf import UKF_NE, UKF_NX
from aphi.sim.params import (
    NXS,
    SimParams,
    SimState,
)
from aphi.sim.scenario import Scenario, initial_state


def hover_rotor_speed(cfg: AphiConfig) -> float:
    """``Omega`` (rad/s) at which the four rotors carry the weight."""
    return math.sqrt(cfg.vehicle.m * cfg.vehicle.g / (4.0 * cfg.vehicle.rotors.c_f))


def _check_estimator(cfg: AphiConfig) -> None:
    if cfg.sensing.state_source != "estimated":
        return
    mc = cfg.sensing.mocap
    if mc.rate_hz > cfg.rates.control_hz:
        raise ValueError(f"sensing.mocap.rate_hz ({mc.rate_hz}) must not exceed "
                         f"rates.control_hz ({cfg.rates.control_hz}): the filter takes at most "
                         f"one pose per step")


def vehicle_records(c: AphiConfig, s: Scenario) -> SimParams:
    """One vehicle's records: each component's record built by its own ``from_config(cfg,
    scenario)`` (defined next to its kernels), in the order :class:`SimParams` declares them
    (:func:`aphi._records.from_config`).

    Parameters
    ----------
    c : AphiConfig
        The vehicle's validated configuration.
    s : Scenario
        The scenario it flies.
    """
    return from_config(SimParams, c, s)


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
        if c.sensing.feeds("ft_sensor", s.sensing):
            c.check_ft_rates()
        _check_estimator(c)
        c.check_actuators()
    # a vehicle's records depend on its config and scenario only: a batch that repeats the
    # same pair of objects (a population's cases, a benchmark) builds them once
    built: dict[tuple[int, int], SimParams] = {}
    per_vehicle = []
    for c, s in zip(cfgs, scenarios, strict=True):
        key = (id(c), id(s))
        if key not in built:
            built[key] = vehicle_records(c, s)
        per_vehicle.append(built[key])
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
