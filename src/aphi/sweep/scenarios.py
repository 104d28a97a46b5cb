"""What a sweep sample runs (scenarios) and what it reports (metrics, from the log).

Metrics of the robustness study use the analytic disturbance wrenches of
:mod:`aphi.control.robustness` evaluated along the logged true and measured states, so the
simulated disturbance can be set beside its closed-form prediction.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from aphi.config.models import AphiConfig
from aphi.control.robustness import (
    closed_loop_torque_noise,
    damping_injection_disturbance,
    energy_shaping_disturbance,
    target_rotational_residual,
    wrench_compensation_disturbance,
)
from aphi.sim.log import SimLog
from aphi.sim.simulator import Scenario

__all__ = ["METRICS", "SCENARIOS"]


def _hover(cfg: AphiConfig, duration: float | None) -> Scenario:
    return Scenario.hover(cfg, duration or 5.0)


def _hover_push(cfg: AphiConfig, duration: float | None) -> Scenario:
    hp = cfg.experiments.hover_push
    return Scenario.hover(cfg, duration or hp.duration_s, hp.hover_position_world_m, hp.push)


SCENARIOS: dict[str, Callable[[AphiConfig, float | None], Scenario]] = {
    "hover": _hover,
    "hover-push": _hover_push,
}
"""Sweepable scenarios: name -> (config, duration or None) -> Scenario."""


def _settled(log: SimLog) -> np.ndarray:
    """Samples after the first second (start-up transients of filters and observers)."""
    return log.t >= min(1.0, 0.2 * float(log.t[-1]))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(np.atleast_2d(x.T).T ** 2, axis=-1))))


def _di(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    k = np.nonzero(_settled(log))[0]
    q = np.c_[log["p"], log["eta"]]
    qd = np.c_[log["v"], log["eta_dot"]]
    return np.array([damping_injection_disturbance(q[j], qd[j], log["q_meas"][j],
                                                   log["q_dot_meas"][j], cfg.vehicle,
                                                   cfg.idapbc) for j in k])


def _co(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    k = np.nonzero(_settled(log))[0]
    return np.array([wrench_compensation_disturbance(log["eta"][j], log["q_meas"][j, 3:6],
                                                     log["w_ext"][j], log["w_ctrl"][j],
                                                     cfg.vehicle, cfg.idapbc) for j in k])


def _es(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    k = _settled(log)
    return np.array([energy_shaping_disturbance(n, cfg.idapbc)
                     for n in log["q_meas"][k, 3:6] - log["eta"][k]])


def _torque_residual(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    """The target-dynamics residual of the rotation on the physical plant at each settled
    logged step (the simulated closed-loop torque disturbance)."""
    k = np.nonzero(_settled(log))[0]
    x = np.c_[log["p"], log["v"], log["eta"], log["omega"]]
    return np.array([target_rotational_residual(x[j], log["u_actual"][j], log["w_ext"][j],
                                                log["eta_star"][j], log["u_o"][j],
                                                cfg.vehicle, cfg.idapbc) for j in k])


def _torque_noise(log: SimLog) -> tuple[np.ndarray, np.ndarray]:
    k = _settled(log)
    return log["eta"][k], (log["w_ctrl"] - log["w_ext"])[k, 3:]


def _printed_torque(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    _, tn = _torque_noise(log)
    return tn @ (np.eye(3) - np.asarray(cfg.idapbc.N)).T


def _closed_loop_torque(cfg: AphiConfig, log: SimLog) -> np.ndarray:
    eta, tn = _torque_noise(log)
    return np.array([closed_loop_torque_noise(e, n, cfg.vehicle, cfg.idapbc)
                     for e, n in zip(eta, tn, strict=True)])


def _pos_err(log: SimLog) -> np.ndarray:
    return (log["p"] - log["p_d"])[_settled(log)]


METRICS: dict[str, Callable[[AphiConfig, SimLog], float]] = {
    "rms_position_error_m": lambda c, lg: _rms(_pos_err(lg)),
    "rms_horizontal_position_error_m": lambda c, lg: _rms(_pos_err(lg)[:, :2]),
    "rms_vertical_position_error_m": lambda c, lg: _rms(_pos_err(lg)[:, 2]),
    "max_position_error_m": lambda c, lg: float(np.linalg.norm(_pos_err(lg), axis=1).max()),
    "rms_attitude_error_rad": lambda c, lg: _rms((lg["eta"] - lg["eta_star"])[_settled(lg)]),
    "peak_pitch_rad": lambda c, lg: float(np.abs(lg["eta"][:, 1]).max()),
    "rms_di_force_N": lambda c, lg: _rms(_di(c, lg)[:, :3]),
    "rms_di_torque_Nm": lambda c, lg: _rms(_di(c, lg)[:, 3:]),
    "rms_co_force_N": lambda c, lg: _rms(_co(c, lg)[:, :3]),
    "rms_co_horizontal_force_N": lambda c, lg: _rms(_co(c, lg)[:, :2]),
    "max_es_force_N": lambda c, lg: float(np.abs(_es(c, lg)[:, :3]).max()),
    "max_es_torque_Nm": lambda c, lg: float(np.abs(_es(c, lg)[:, 3:]).max()),
    "max_Kp_eta_noise_Nm": lambda c, lg: float(np.abs(
        (lg["q_meas"][:, 3:6] - lg["eta"]) @ np.asarray(c.idapbc.K_p).T).max()),
    "rms_wrench_error_force_N": lambda c, lg: _rms((lg["w_ctrl"] - lg["w_ext"])[:, :3]),
    "rms_torque_residual_Nm": lambda c, lg: _rms(_torque_residual(c, lg)),
    "rms_torque_noise_printed_Nm": lambda c, lg: _rms(_printed_torque(c, lg)),
    "rms_torque_noise_closed_loop_Nm": lambda c, lg: _rms(_closed_loop_torque(c, lg)),
}
"""Metric name -> (config, log) -> number."""
