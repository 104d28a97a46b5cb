"""Metrics computed from logs: settling time, peaks, system identification, energy balance.

Definitions (used by every experiment and quoted in the docs):

* **settling time** of a signal ``y`` after an event at ``t0``: with ``y0`` the mean of ``y`` over
  the 0.2 s before ``t0`` and ``peak = max |y - y0|`` after ``t0``, the time from ``t0`` to the
  last instant at which ``|y - y0| > band * peak`` (band 2 %). ``None`` if ``y`` is still outside
  the band in the last 5 % of the record (not settled within the run).
* **identified inertia**: least-squares fit of ``tau = N eta_dd + D eta_d + K (eta - eta*)`` on
  one Euler axis, with ``eta_dd`` the central difference of the logged ``eta_dot`` and ``tau``
  the true external torque; this is how one would identify the apparent dynamics of a real
  vehicle from flight data, and it is exact for the target dynamics (28) up to sampling.
* **state estimation** (``state_source = estimated``): RMS of the estimate's position (m) and
  attitude (rad, ZYX angles) errors against the true state, the mean NEES (15 dof) and NIS
  (6 dof); with the rotor model, the fraction of control steps at which the allocation
  saturated.
* **energy balance residual**: ``max_t |H_d(t) - H_d(0) - (E_in - E_diss + W_ref)(t)|`` divided
  by the total absolute supplied energy ``int |P_in| dt`` (Proposition 2). With the rotor model
  the rotors' deviation from the IDA-PBC input is a port of its own, ``E_act``
  (:mod:`aphi.sim.integrator`); ``residual_with_actuator_port_relative`` books it, which
  checks the bookkeeping, while ``residual_relative`` (without it) measures how far the
  actuators break the balance of Proposition 2. With an energy tank that meters the actuator
  port (``idapbc.tank.actuator_port``), ``extended_residual_relative`` is the balance of
  ``H_d + T`` and ``extended_residual_with_unpaid_relative`` books the port's work the tank
  could not pay: what is left is the meter's error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from aphi.config.models import AphiConfig
from aphi.sim.log import SimLog

__all__ = ["CORNER_GUARD_S", "CORNER_NEIGHBOURS_S", "Identification", "corner_jump_ratio",
           "energy_balance", "energy_residual", "identify_axis", "percent_text",
           "settling_time", "stack_metrics"]

CORNER_GUARD_S = 0.003
"""Half-width (s) of the window around a reference corner in which a spike would fall."""
CORNER_NEIGHBOURS_S = 0.05
"""How far (s) either side of that window the neighbouring steps reach."""


def percent_text(v: float | None) -> str:
    """A fraction as a percentage with one decimal for a claim's text, or "not measured"."""
    return "not measured" if v is None else f"{100 * v:.1f} %"


def settling_time(t: np.ndarray, y: np.ndarray, t0: float, band: float = 0.02) -> float | None:
    """Settling time (s) of ``y`` after ``t0`` into ``band`` x its peak deviation (see above)."""
    before = (t < t0) & (t >= t0 - 0.2)
    y0 = float(np.mean(y[before])) if np.any(before) else float(y[0])
    after = t >= t0
    dev = np.abs(y[after] - y0)
    ta = t[after]
    if dev.size == 0 or float(dev.max()) == 0.0:
        return 0.0
    outside = np.nonzero(dev > band * dev.max())[0]
    last = int(outside[-1])
    if ta[last] > ta[0] + 0.95 * (ta[-1] - ta[0]):
        return None
    return float(ta[min(last + 1, ta.size - 1)] - t0)


@dataclass(frozen=True)
class Identification:
    """Apparent rotational dynamics on one Euler axis: ``N eta_dd + D eta_d + K eta_e = tau``."""

    N: float
    K_p: float
    K_bar_R: float
    rms_residual: float
    """RMS of the fit residual (N m)."""

    def as_dict(self) -> dict[str, float]:
        return {"N": self.N, "K_p": self.K_p, "K_bar_R": self.K_bar_R,
                "rms_residual_Nm": self.rms_residual}


def identify_axis(log: SimLog, axis: int, t_from: float, t_to: float) -> Identification:
    """Least-squares identification of the apparent inertia, stiffness and damping."""
    t = log.t
    dt = float(t[1] - t[0])
    eta = log["eta"][:, axis]
    eta_d = log["eta_dot"][:, axis]
    eta_e = eta - log["eta_star"][:, axis]
    tau = log["w_ext"][:, 3 + axis]
    k = np.nonzero((t >= t_from) & (t <= t_to))[0]
    k = k[(k >= 1) & (k <= len(t) - 2)]
    eta_dd = (eta_d[k + 1] - eta_d[k - 1]) / (2.0 * dt)
    A = np.column_stack([eta_dd, eta_d[k], eta_e[k]])
    coef, *_ = np.linalg.lstsq(A, tau[k], rcond=None)
    resid = A @ coef - tau[k]
    return Identification(float(coef[0]), float(coef[2]), float(coef[1]),
                          float(np.sqrt(np.mean(resid**2))))


def energy_residual(log: SimLog) -> np.ndarray:
    """``H_d(t) - H_d(0) - (E_in - E_diss + W_ref)(t)`` (J): what the bookkeeping of
    Proposition 2 does not explain (zero-order hold, wrench mismatch)."""
    Hd = log["H_d"]
    return (Hd - Hd[0]) - (log["E_in"] - log["E_diss"] + log["W_ref"])


def energy_balance(log: SimLog) -> dict[str, Any]:
    """Energy bookkeeping of Proposition 2 over a run (J) and the relative residual; the
    relative residual is None (with ``residual_note``) when no energy moved at all, since a
    ratio to nothing measures nothing."""
    Hd = log["H_d"]
    res = energy_residual(log)
    scale = float(log["E_abs"][-1] + log["E_diss"][-1] + np.abs(np.diff(log["W_ref"])).sum())
    out: dict[str, Any] = {
        "delta_H_d_J": float(Hd[-1] - Hd[0]),
        "supplied_J": float(log["E_in"][-1]),
        "dissipated_J": float(log["E_diss"][-1]),
        "set_point_work_J": float(log["W_ref"][-1]),
        "residual_max_J": float(np.abs(res).max()),
        "residual_relative": float(np.abs(res).max() / scale) if scale > 0 else None,
    }
    if scale <= 0:
        out["residual_note"] = ("no energy was supplied, dissipated or moved by the set point "
                                "during the run, so the balance was not exercised")
    w_sw = log["W_switch"]
    if np.any(w_sw != 0.0):
        # variable impedance: the work of the gain switching on H_d, a port of its own
        out["switching_work_J"] = float(w_sw[-1])
        out["residual_with_switching_relative"] = (
            float(np.abs(res - w_sw).max() / scale) if scale > 0 else None)
    tank = log["tank_J"]
    if np.any(tank != 0.0):
        # the tank: (H_d + T) changes by E_in - E_diss + W_ref + harvested - spilled
        ext = ((Hd + tank) - (Hd[0] + tank[0])) - (
            log["E_in"] - log["E_diss"] + log["W_ref"] + log["tank_harvested_J"]
            - log["tank_spilled_J"])
        out["tank"] = {
            "min_J": float(tank.min()), "final_J": float(tank[-1]),
            "paid_J": float(log["tank_paid_J"][-1]),
            "refunded_J": float(log["tank_refunded_J"][-1]),
            "harvested_J": float(log["tank_harvested_J"][-1]),
            "spilled_J": float(log["tank_spilled_J"][-1]),
        }
        out["extended_residual_relative"] = (float(np.abs(ext).max() / scale) if scale > 0
                                             else None)
        paid = log["tank_actuator_paid_J"]
        if (np.any(paid != 0.0) or np.any(log["tank_actuator_refunded_J"] != 0.0)
                or np.any(log["tank_actuator_unpaid_J"] != 0.0)):
            # the tank also paid the metered actuator port: (H_d + T) then changes by the
            # port's true work minus what the tank booked, i.e. the unpaid work plus the
            # meter's error
            unpaid = log["tank_actuator_unpaid_J"]
            out["tank"] |= {"actuator_paid_J": float(paid[-1]),
                            "actuator_refunded_J": float(log["tank_actuator_refunded_J"][-1]),
                            "actuator_unpaid_J": float(unpaid[-1])}
            out["extended_residual_with_unpaid_relative"] = (
                float(np.abs(ext - unpaid).max() / scale) if scale > 0 else None)
    e_act = log["E_act"]
    if np.any(np.isfinite(e_act)) and np.any(e_act != 0.0):
        # the rotors' deviation from the IDA-PBC input, booked as a port of its own
        res_act = res - e_act
        out["actuator_port_J"] = float(e_act[-1])
        out["residual_with_actuator_port_relative"] = (
            float(np.abs(res_act).max() / scale) if scale > 0 else None)
    return out


def corner_jump_ratio(log: SimLog, corners: list[float], signal: str = "omega_cmd"
                      ) -> float | None:
    """The largest one-step jump of a rotor-speed signal (``omega_cmd``, the command, or
    ``omega_des``, the law's allocation; any rotor, rad/s per logged step) within
    :data:`CORNER_GUARD_S` of a corner of the reference, divided by the largest jump over the
    :data:`CORNER_NEIGHBOURS_S` either side of that window: the worst ratio over ``corners``
    (s). A differentiation that straddles a kink of the reference, or a step of the law
    itself, shows as a ratio far above 1. None without the rotor model or a corner inside
    the log."""
    cmd = log[signal]
    if not np.all(np.isfinite(cmd)) or len(log) < 3:
        return None
    t = log.t[1:]
    jump = np.abs(np.diff(cmd, axis=0)).max(axis=1)
    worst = None
    for tc in corners:
        near = np.abs(t - tc) <= CORNER_GUARD_S
        side = (np.abs(t - tc) > CORNER_GUARD_S) & (np.abs(t - tc) <= CORNER_GUARD_S
                                                    + CORNER_NEIGHBOURS_S)
        if not near.any() or not side.any():
            continue
        ref = float(jump[side].max())
        r = float(jump[near].max()) / ref if ref > 0.0 else (0.0 if jump[near].max() == 0.0
                                                             else float("inf"))
        worst = r if worst is None else max(worst, r)
    return worst


def stack_metrics(cfg: AphiConfig, log: SimLog) -> dict[str, float]:
    """Metrics of the realistic stack's parts that ``cfg`` has on (see above)."""
    out: dict[str, float] = {}
    nees = log["est_nees"]
    if np.any(np.isfinite(nees)):
        dp = log["q_meas"][:, :3] - log["p"]
        da = np.angle(np.exp(1j * (log["q_meas"][:, 3:] - log["eta"])))
        nis = log["est_nis"]
        out.update({
            "estimate_position_rmse_m": float(np.sqrt(np.mean(np.sum(dp ** 2, axis=1)))),
            "estimate_attitude_rmse_rad": float(np.sqrt(np.mean(np.sum(da ** 2, axis=1)))),
            "estimate_mean_nees": float(np.nanmean(nees)),
            "estimate_mean_nis": float(np.nanmean(nis)) if np.any(np.isfinite(nis)) else
            float("nan"),
        })
    if cfg.vehicle.rotors.enabled:
        out["rotor_saturation_fraction"] = float(np.mean(log["saturation"] > 0))
    return out
