"""Build the compiled loop's inputs from validated configs and run it (single or batched).

```python
from aphi import load_config
from aphi.sim import Scenario, simulate
cfg = load_config("paper")
log = simulate(cfg, Scenario.hover(cfg, duration_s=2.0))
log["eta"][:, 1]                                                   # pitch (rad)
```
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from aphi._records import allocate, stack
from aphi.config.models import AphiConfig, WrenchProfileConfig
from aphi.control.actuator_compensation import compensation_record, new_effectiveness_state
from aphi.control.idapbc import controller_record
from aphi.control.impedance import I_TANK, IMP_WIDTH, impedance_record
from aphi.control.indi import indi_record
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
from aphi.sensing.ukf import MEAS_WIDTH, UKF_NE, UKF_NX, UkfParams, ukf_weights
from aphi.sim.contact import contact_record
from aphi.sim.disturbances import schedule_record
from aphi.sim.log import SimLog
from aphi.sim.loop import LOG_WIDTH, advance, threads
from aphi.sim.params import (
    NXS,
    WRENCH_SOURCES,
    WS_FT,
    WS_MOMENTUM,
    WS_OBSERVER,
    LoopParams,
    SimParams,
    SimState,
)
from aphi.sim.reference import hover_reference, waypoints_record

__all__ = ["STATUS_TEXT", "Scenario", "SimulationError", "build_params", "check_run_size",
           "initial_estimate",
           "initial_state", "mocap_latency_steps", "simulate", "simulate_batch", "simulate_batches"]

ProgressFn = Callable[[float], None]


class SimulationError(RuntimeError):
    """A run stopped early (singular attitude or non-finite numbers); the partial log is kept
    in ``.log``."""

    def __init__(self, message: str, log: SimLog | None = None) -> None:
        super().__init__(message)
        self.log = log


@dataclass
class Scenario:
    """What a run does: a reference, scheduled wrenches, a duration and an initial state.

    Parameters
    ----------
    reference : ndarray
        Waypoints ``(n, 4)``: ``[t_s, x, y, z]`` world NED (m), or ``(n, 5)`` with a pressing
        force (N, upward) as the last column.
    duration_s : float
        Length of the run (s).
    wrenches : sequence of WrenchProfileConfig
        Scheduled external wrenches (pushes; at the CoM or the tool tip).
    x0 : ndarray or None
        Initial plant state (12,); None: at rest at the first waypoint, level, yaw psi*.
    ceiling : ndarray or None
        Ceiling profile ``(n, 2)`` ``[x, z_c]`` for tool-tip contact (None: no contact).
    log_every : int
        Log one control step in this many (sweeps log at a lower rate to save memory).
    sensing : {"auto", "all"}
        ``auto``: run only what the configured wrench source needs; ``all``: also run the F/T
        sensor and both observers (to compare them), whatever feeds the controller.
    """

    reference: np.ndarray
    duration_s: float
    wrenches: Sequence[WrenchProfileConfig] = field(default_factory=list)
    x0: np.ndarray | None = None
    ceiling: np.ndarray | None = None
    log_every: int = 1
    sensing: Literal["auto", "all"] = "auto"

    @classmethod
    def hover(
        cls, cfg: AphiConfig, duration_s: float, position_world_m: np.ndarray | None = None,
        wrenches: Sequence[WrenchProfileConfig] = (),
    ) -> Scenario:
        """Hold a position for ``duration_s`` (a constant reference), with ``wrenches``.

        Parameters
        ----------
        cfg : AphiConfig
            The configuration (its hover-push experiment's position is the default).
        duration_s : float
            Length of the run (s).
        position_world_m : ndarray or None
            Where to hover (3, NED world, m); None:
            ``experiments.hover_push.hover_position_world_m``.
        wrenches : sequence of WrenchProfileConfig
            Scheduled external wrenches.
        """
        pos = (cfg.experiments.hover_push.hover_position_world_m
               if position_world_m is None else position_world_m)
        return cls(hover_reference(pos), duration_s, list(wrenches))

    def __post_init__(self) -> None:
        from aphi._validation import as_finite, real_array

        ref = real_array("Scenario.reference", self.reference, "a table of real numbers"
                         ).astype(float)
        if ref.ndim != 2 or ref.shape[1] not in (4, 5) or ref.shape[0] < 1:
            raise ValueError("Scenario.reference must have shape (n, 4) [t_s, x, y, z] or "
                             "(n, 5) [t_s, x, y, z, f_press_N]")
        if ref.shape[1] == 4:
            ref = np.column_stack([ref, np.zeros(len(ref))])
        if not np.all(np.isfinite(ref)):
            raise ValueError("Scenario.reference contains a non-finite number")
        if np.any(np.diff(ref[:, 0]) <= 0):
            raise ValueError("Scenario.reference times must be strictly increasing")
        duration = as_finite("Scenario.duration_s", self.duration_s)
        if not duration > 0:
            raise ValueError(f"Scenario.duration_s must be > 0, got {self.duration_s}")
        self.duration_s = duration
        self.reference = ref
        if (isinstance(self.log_every, bool) or not isinstance(self.log_every, int | np.integer)
                or int(self.log_every) < 1):
            raise ValueError(f"Scenario.log_every must be an integer >= 1, got "
                             f"{self.log_every!r}")
        if self.ceiling is not None:
            c = real_array("Scenario.ceiling", self.ceiling, "a table of real numbers"
                           ).astype(float)
            if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] < 2 or not np.all(np.isfinite(c)):
                raise ValueError("Scenario.ceiling must be a finite (n >= 2, 2) table [x, z_c]")
            if np.any(np.diff(c[:, 0]) <= 0):
                raise ValueError("Scenario.ceiling: x must be strictly increasing (the ceiling "
                                 "must be a function of the horizontal position)")
            self.ceiling = c
        if self.x0 is not None:
            x0 = real_array("Scenario.x0", self.x0, "12 real numbers").astype(float)
            if x0.shape != (12,) or not np.all(np.isfinite(x0)):
                raise ValueError("Scenario.x0 must be 12 finite numbers [p, v, eta, omega]")
            self.x0 = x0


def initial_state(cfg: AphiConfig, scenario: Scenario) -> np.ndarray:
    """Plant state at t = 0 (12,)."""
    if scenario.x0 is not None:
        return np.asarray(scenario.x0, dtype=float)
    x0 = np.zeros(12)
    x0[:3] = scenario.reference[0, 1:4]
    x0[8] = cfg.tracker.psi_star_rad
    return x0


def n_steps(cfg: AphiConfig, scenario: Scenario) -> int:
    return round(scenario.duration_s * cfg.rates.control_hz) + 1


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
                    ukf_weights(sens.ukf.alpha, sens.ukf.beta, sens.ukf.kappa))
    return SimParams(
        loop=LoopParams(1.0 / c.rates.control_hz, c.rates.substeps, int(s.log_every),
                        WRENCH_SOURCES[sens.wrench_source],
                        int(sens.state_source == "estimated")),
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
        ftp=ft_pipeline_record(sens.ft_pipeline, sens.ft_sensor.rate_hz),
        obs=observer_record(_uses(c, s, WS_OBSERVER) or (sens.ft_fallback.enabled
                                                          and _uses(c, s, WS_FT)),
                            _uses(c, s, WS_MOMENTUM)
                            or c.actuator_compensation.effectiveness_estimation,
                            c.vehicle, sens.observer),
        imu=imu_record(sens.imu),
        mocap=mocap_record(sens.mocap, mocap_latency_steps(c)),
        ukf=ukf,
        imp=impedance_record(c.idapbc, c.vehicle.rotors.enabled),
        fth=ft_health_record(sens),
        indi=indi_record(c),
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
    )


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


def _free_memory_bytes() -> int:
    """Free physical memory (bytes), or the total if the system does not say."""
    try:
        pages = os.sysconf("SC_AVPHYS_PAGES")
        size = os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 << 30
    return int(pages) * int(size)


def delay_lines(cfgs: Sequence[AphiConfig]) -> tuple[int, int]:
    """``(B, L)``: the length of the state estimator's delay line (motion-capture latency in
    control steps, + 2) and of the ESC telemetry's (its delay in control steps, + 1), the
    longest over the batch."""
    B = max([mocap_latency_steps(c) + 2 for c in cfgs
             if c.sensing.state_source == "estimated"], default=1)
    L = max(round(c.vehicle.rotors.telemetry.delay_s * c.rates.control_hz) + 1 for c in cfgs)
    return B, L


def check_applicable(cfg: AphiConfig, scenario: Scenario) -> None:
    """ValueError naming the entry when a configured fault cannot act in this run: it starts
    at or after the end, it is shorter than the period of what it acts on (it may touch no
    sample), or (F/T faults) the F/T sensor does not run in this flight. A fault the run cannot
    apply would otherwise be "survived" without having happened."""
    end = scenario.duration_s
    ft = cfg.sensing.ft_sensor
    if cfg.sensing.ft_faults and not (cfg.sensing.wrench_source == "ft_sensor"
                                      or scenario.sensing == "all"):
        raise ValueError(f"sensing.ft_faults: the F/T sensor does not run in this flight "
                         f"(sensing.wrench_source = {cfg.sensing.wrench_source!r}), so its "
                         "faults cannot be applied; set sensing.wrench_source = 'ft_sensor' "
                         "or drop the faults")
    groups: list[tuple[str, Sequence[Any], float, str]] = [
        ("sensing.ft_faults", cfg.sensing.ft_faults, 1.0 / ft.rate_hz, "F/T sample"),
        ("vehicle.rotors.faults", cfg.vehicle.rotors.faults, 1.0 / cfg.rates.physics_hz,
         "physics step")]
    for where, faults, period, what in groups:
        for i, f in enumerate(faults):
            if f.start_s >= end:
                raise ValueError(f"{where}.{i}.start_s ({f.start_s:g} s) is at or after the end "
                                 f"of the run ({end:g} s): the fault would never act")
            if f.duration_s < period:
                raise ValueError(f"{where}.{i}.duration_s ({f.duration_s:g} s) is shorter than "
                                 f"one {what} ({period:g} s): the fault may touch no sample")
    period = 1.0 / cfg.sensing.mocap.rate_hz
    for i, (t0, t1) in enumerate(cfg.sensing.mocap.dropout_windows_s):
        if cfg.sensing.state_source != "estimated":
            raise ValueError("sensing.mocap.dropout_windows_s: motion capture is used only "
                             "with sensing.state_source = 'estimated'; the dropouts cannot be "
                             "applied")
        if t0 >= end:
            raise ValueError(f"sensing.mocap.dropout_windows_s.{i} starts at {t0:g} s, at or "
                             f"after the end of the run ({end:g} s)")
        if t1 - t0 < period:
            raise ValueError(f"sensing.mocap.dropout_windows_s.{i} lasts {t1 - t0:g} s, "
                             f"shorter than one motion-capture period ({period:g} s)")


def check_run_size(cfgs: Sequence[AphiConfig], scenarios: Sequence[Scenario]) -> int:
    """The bytes a batch of these runs allocates: its log and its delay lines (the state
    estimator's buffer of the motion-capture latency, the telemetry's delay); ValueError
    naming the cause when they would not fit in half of the free memory, or when a
    configured fault cannot act in its run (:func:`check_applicable`); checked before
    anything is allocated or run."""
    for c, sc in zip(cfgs, scenarios, strict=True):
        check_applicable(c, sc)
    steps = [n_steps(c, s) for c, s in zip(cfgs, scenarios, strict=True)]
    rows = max((n - 1) // max(1, int(s.log_every)) + 1
               for n, s in zip(steps, scenarios, strict=True))
    log_bytes = len(cfgs) * rows * LOG_WIDTH * 8
    B, L = delay_lines(cfgs)
    line_bytes = len(cfgs) * 8 * (B * (UKF_NX + UKF_NE * UKF_NE + 6 + MEAS_WIDTH) + L * 8)
    need = log_bytes + line_bytes
    free = _free_memory_bytes()
    if need > free // 2:
        if line_bytes > log_bytes:
            raise ValueError(
                f"the delay lines of this run would take {line_bytes / 2**30:.3g} GiB "
                f"({len(cfgs)} vehicle(s); motion-capture latency {B - 2} control steps, "
                f"telemetry delay {L - 1}), more than half of the {free / 2**30:.3g} GiB of "
                "free memory; lower sensing.mocap.latency_s or "
                "vehicle.rotors.telemetry.delay_s")
        longest = max(s.duration_s for s in scenarios)
        raise ValueError(
            f"the log of this run would take {log_bytes / 2**30:.3g} GiB ({len(cfgs)} "
            f"vehicle(s) x {rows} logged steps x {LOG_WIDTH} numbers x 8 bytes), more than "
            f"half of the {free / 2**30:.3g} GiB of free memory; shorten the run (longest "
            f"duration {longest:g} s) or log fewer steps (log_every)")
    return need


STATUS_TEXT = {1: "attitude reached the Euler singularity (|cos theta| < 1e-3)",
                2: "a non-finite number appeared (input or state); the input was not applied",
                3: "the state estimator failed (covariance not positive definite or a "
                   "non-finite estimate); the input was not applied"}


def simulate_batch(
    cfgs: Sequence[AphiConfig],
    scenarios: Sequence[Scenario],
    progress: ProgressFn | None = None,
    chunk_s: float = 0.5,
    raise_on_failure: bool = True,
) -> list[SimLog]:
    """Run vehicles side by side in the compiled loop; returns one :class:`SimLog` each.

    The loop runs in chunks of ``chunk_s`` simulated seconds so that ``progress(fraction)`` can
    be reported; chunking does not change the result (the loop state carries over exactly).

    Parameters
    ----------
    cfgs : sequence of AphiConfig
        One configuration per vehicle.
    scenarios : sequence of Scenario
        One scenario per vehicle (the same length as ``cfgs``).
    progress : callable or None
        ``progress(fraction)``, called between chunks; None: silent.
    chunk_s : float
        Simulated seconds between progress reports (does not change the result).
    raise_on_failure : bool
        Raise :class:`SimulationError` when a vehicle fails (diverges); False: its log stops
        there and carries the status.
    """
    check_run_size(cfgs, scenarios)
    P = build_params(cfgs, scenarios)
    S = build_state(cfgs, scenarios, P)
    steps = [n_steps(c, s) for c, s in zip(cfgs, scenarios, strict=True)]
    k_total = max(steps)
    every = [int(s.log_every) for s in scenarios]
    log = np.full((len(cfgs), max((n - 1) // e + 1 for n, e in zip(steps, every, strict=True)),
                   LOG_WIDTH), np.nan)
    chunk = max(1, round(chunk_s * min(c.rates.control_hz for c in cfgs)))
    k = 0
    while k < k_total:
        k = min(k + chunk, k_total)
        advance(P, S, k, log)
        if progress is not None:
            progress(k / k_total)
    out = []
    for i, (cfg, n, e) in enumerate(zip(cfgs, steps, every, strict=True)):
        status = int(S.status[i])
        done = int(min(S.k[i], n))
        rows = (done - 1) // e + 1 if done else 0
        # a view (each vehicle's rows are contiguous): no second copy of the batch's logs
        lg = SimLog(log[i, :rows], status=STATUS_TEXT.get(status, "ok"))
        if status and raise_on_failure:
            raise SimulationError(f"run stopped at t = {done / cfg.rates.control_hz:.3f} s: "
                                  f"{STATUS_TEXT[status]}", lg)
        out.append(lg)
    return out


LOG_BUDGET_BYTES = 48 << 20
"""Log memory one group of :func:`simulate_batches` may take (bytes)."""


def simulate_batches(
    cfgs: Sequence[AphiConfig],
    scenarios: Sequence[Scenario],
    raise_on_failure: bool = False,
    log_budget_bytes: int = LOG_BUDGET_BYTES,
) -> Iterator[SimLog]:
    """The logs of :func:`simulate_batch`, one per vehicle in order, from consecutive groups
    of vehicles whose logs take at most ``log_budget_bytes`` together (and at least as many
    vehicles as threads, or one): a scan that reduces each log to a few numbers holds one
    group's logs at a time instead of all of them. The results are those of one batch (the
    vehicles are independent).

    Parameters
    ----------
    cfgs : sequence of AphiConfig
        One configuration per vehicle.
    scenarios : sequence of Scenario
        One scenario per vehicle.
    raise_on_failure : bool
        As in :func:`simulate_batch`.
    log_budget_bytes : int
        The most memory the logs of one group may take (bytes)."""
    check_run_size(cfgs, scenarios)
    per = [((n_steps(c, s) - 1) // max(1, int(s.log_every)) + 1) * LOG_WIDTH * 8
           for c, s in zip(cfgs, scenarios, strict=True)]
    least = threads()
    start = 0
    while start < len(cfgs):
        stop, used = start, 0
        while stop < len(cfgs) and (stop - start < least or used + per[stop]
                                    <= log_budget_bytes):
            used += per[stop]
            stop += 1
        logs = simulate_batch(cfgs[start:stop], scenarios[start:stop],
                              raise_on_failure=raise_on_failure)
        start = stop
        while len(logs) > 1:
            yield logs.pop(0)
        # the group's last log as a copy: the group's array goes as soon as the caller
        # drops the earlier logs, not when it drops this one (after the next group is built)
        yield logs.pop().copy()


def simulate(
    cfg: AphiConfig, scenario: Scenario, progress: ProgressFn | None = None,
    chunk_s: float = 0.5,
) -> SimLog:
    """Run one vehicle (a batch of one).

    Parameters
    ----------
    cfg : AphiConfig
        The vehicle's configuration.
    scenario : Scenario
        What it does.
    progress : callable or None
        ``progress(fraction)``, called between chunks; None: silent.
    chunk_s : float
        Simulated seconds between progress reports (does not change the result).
    """
    return simulate_batch([cfg], [scenario], progress=progress, chunk_s=chunk_s)[0]
