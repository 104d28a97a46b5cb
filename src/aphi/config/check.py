"""Checks of a configuration before it is flown (``aphi config check``).

Each check is a :class:`Check`: what it tests, whether it holds (or ``None`` for a figure
that informs without a pass mark), the numbers, and what to change when it fails.

* Remark 1: ``K_bar_R - k_d N`` positive definite (the injected damping is dissipative).
* The apparent mass ``m_d`` against ``vehicle.m`` (``m_d`` does not follow ``m``): a
  difference is reported with what it costs, without a pass mark (reshaping the mass is a
  design choice).
* With the rotor model: the hover inside the rotors' speed range, and the static rotor speeds
  of the hover-push experiment's peak push (thrust ``m g + f_z`` and the push's torque about
  the centre of mass, allocated exactly; the transient needs more).
* The Sec. 2.4 disturbances at hover from the configured noise (``sensing.noise``): the
  energy shaping's ``K_p eta_N``, the damping injection's ``N K_R N eta_dot_N``, the wrench
  compensation's force ``|m - m_d| / m f_N`` and its closed-loop torque
  ``(I - N M_qr^-1) tau_N`` (:mod:`aphi.control.robustness`).
* The internal stability of the whole compiled loop about hover: the eigenvalues of its
  linearization (:func:`aphi.sim.linearize.closed_loop_eigenvalues`), which see the modes a
  transfer function hides (the lag compensation's included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aphi.config.models import AphiConfig

__all__ = ["Check", "check_config", "loop_stability", "push_rotor_speeds", "slowest_decay_rate",
           "stability_config"]


@dataclass(frozen=True)
class Check:
    """One check of :func:`check_config`."""

    label: str
    holds: bool | None
    """True / False; None: a figure without a pass mark."""
    detail: str = ""
    fix: str = ""
    """What to change when it does not hold."""


def _remark1(cfg: AphiConfig) -> Check:
    g = cfg.idapbc
    bound = float(np.linalg.eigvals(np.linalg.inv(g.N) @ g.K_bar_R).real.min())
    return Check("Remark 1 (K_R positive definite)", bool(g.remark1_holds),
                 f"k_d = {g.k_d:g} 1/s, min eig(N^-1 K_bar_R) = {bound:.4g} 1/s",
                 f"lower idapbc.k_d below {bound:.4g}, or raise idapbc.K_bar_R")


def _rotor_checks(cfg: AphiConfig) -> list[Check]:
    from aphi.sim.simulator import hover_rotor_speed

    rot = cfg.vehicle.rotors
    lo, hi = rot.omega_min_radps, rot.omega_max_radps
    w = hover_rotor_speed(cfg)
    out = [Check("hover inside the rotors' speed range", bool(lo <= w <= hi),
                 f"hover at {w:.0f} rad/s, range [{lo:g}, {hi:g}] rad/s",
                 "raise vehicle.rotors.omega_max_radps or c_f (or lower omega_min_radps)")]
    speeds = push_rotor_speeds(cfg)
    worst = (float(speeds.min()), float(speeds.max())) if speeds.size else None
    if worst is not None:
        ok = lo <= worst[0] and worst[1] <= hi
        out.append(Check("hover-push's peak push inside the rotors' speed range (static)", ok,
                         f"rotor speeds {worst[0]:.0f} to {worst[1]:.0f} rad/s, range "
                         f"[{lo:g}, {hi:g}] rad/s; the transient needs more",
                         "lower experiments.hover_push.push, or raise "
                         "vehicle.rotors.omega_max_radps"))
    return out


def push_rotor_speeds(cfg: AphiConfig) -> np.ndarray:
    """Rotor speeds (rad/s; ``(n, 4)``, one row per push of ``experiments.hover_push.push``,
    per row of a table profile) that hold the hover statically against each push at its peak:
    thrust ``m g + f_z`` and the rotors' torque opposing the push's torque about the centre of
    mass, level at yaw 0. A squared speed below zero (the rotor would have to push down) is
    returned as a negative speed."""
    from aphi.model.rotors import allocation_matrix

    rot, veh = cfg.vehicle.rotors, cfg.vehicle
    A_inv = np.linalg.inv(allocation_matrix(rot.layout, rot.arm_m, rot.c_f, rot.c_t,
                                            rot.spin_first))
    out = []
    for push in cfg.experiments.hover_push.push:
        if push.profile == "table" and push.table is not None:
            rows = np.asarray(push.table, dtype=float)[:, 1:]
            forces, torques = rows[:, :3], rows[:, 3:]
        else:
            forces, torques = push.force_world_N[None], push.torque_world_Nm[None]
        if isinstance(push.point, str):
            point = veh.tool.tip_body_m if push.point == "tool_tip" else np.zeros(3)
        else:
            point = np.asarray(push.point, dtype=float)
        for f, tw in zip(forces, torques, strict=True):
            tau = np.cross(point, f) + tw + push.torque_body_Nm   # body = world axes here
            s = A_inv @ np.r_[veh.m * veh.g + f[2], -tau]
            out.append(np.sign(s) * np.sqrt(np.abs(s)))
    return np.array(out).reshape(-1, 4)


def _apparent_mass(cfg: AphiConfig) -> Check:
    m, m_d = cfg.vehicle.m, cfg.idapbc.m_d
    return Check("apparent mass m_d equals the vehicle's m (the paper's choice)",
                 True if m_d == m else None,
                 f"m_d = {m_d:g} kg, m = {m:g} kg" + ("" if m_d == m else
                 "; m_d does not follow vehicle.m: with m_d != m a wrench-measurement error "
                 f"reaches the translation (Sec. 2.4); set idapbc.m_d = {m:g} unless you mean "
                 "to reshape the mass"),
                 "")


def _noise_bounds(cfg: AphiConfig) -> list[Check]:
    n, g, veh = cfg.sensing.noise, cfg.idapbc, cfg.vehicle
    if not any(np.any(x > 0) for x in (n.attitude_rad, n.euler_rate_radps, n.wrench)):
        return [Check("Sec. 2.4 disturbances from the configured noise", None,
                      "sensing.noise is zero: none")]
    kind = "std" if n.kind == "gaussian" else "bound"
    es = np.abs(g.K_p @ n.attitude_rad)
    di = np.abs(g.N @ g.K_R @ g.N @ n.euler_rate_radps)
    co_f = abs(veh.m - g.m_d) / veh.m * n.wrench[:3]
    co_t = np.abs((np.eye(3) - g.N @ np.linalg.inv(veh.M_qr)) @ n.wrench[3:])

    def fmt(v: np.ndarray) -> str:
        return "[" + ", ".join(f"{x:.3g}" for x in v) + "]"

    return [Check("Sec. 2.4 disturbances from the configured noise, at hover", None,
                  f"per axis ({kind}): energy shaping K_p eta_N = {fmt(es)} N m; damping "
                  f"injection N K_R N eta_dot_N = {fmt(di)} N m; wrench compensation force "
                  f"|m - m_d|/m f_N = {fmt(co_f)} N (zero at m_d = m), closed-loop torque "
                  f"(I - N M_qr^-1) tau_N = {fmt(co_t)} N m (zero at N = M_qr)")]


def stability_config(cfg: AphiConfig) -> tuple[AphiConfig, list[str]]:
    """The configuration whose loop :func:`loop_stability` linearizes, and what it leaves out:
    ``cfg`` on the true state (the UKF is not linearized) with healthy rotors (the loop the
    controller is designed for).

    Parameters
    ----------
    cfg : AphiConfig
        The configuration as it will fly (not changed).
    """
    from aphi.config.explicit import set_path

    lin, notes = cfg, []
    if cfg.sensing.state_source == "estimated" or cfg.vehicle.rotors.faults:
        lin = cfg.model_copy(deep=True)
    if cfg.sensing.state_source == "estimated":
        set_path(lin, "sensing.state_source", "true")
        notes.append("linearized on the true state (the UKF is not linearized)")
    if cfg.vehicle.rotors.faults:
        set_path(lin, "vehicle.rotors.faults", [])
        notes.append("with healthy rotors (the configured faults are left out)")
    return lin, notes


def slowest_decay_rate(cfg: AphiConfig) -> float:
    """How fast the least stable mode of the loop :func:`loop_stability` linearizes decays:
    ``-ln(max |mu|) / dt`` (1/s; negative: it grows, the loop is unstable), or ``-inf`` when
    the hover to linearize about is not reached.

    Parameters
    ----------
    cfg : AphiConfig
        The configuration as it will fly.
    """
    import math

    from aphi.config.loader import ConfigError
    from aphi.sim.linearize import closed_loop_eigenvalues
    from aphi.sim.simulator import SimulationError

    try:
        r = closed_loop_eigenvalues(stability_config(cfg)[0])
    except ConfigError:
        raise
    except (SimulationError, ValueError):
        return -math.inf
    return -math.log(r["spectral_radius"]) / float(r["dt"])


def loop_stability(cfg: AphiConfig) -> Check:
    """The internal stability of the whole compiled loop of ``cfg`` about hover: the
    eigenvalues of its linearization (:func:`aphi.sim.linearize.closed_loop_eigenvalues`), on
    the true state and with healthy rotors (the UKF and the configured faults are left out:
    the loop is the one the controller is designed for).

    Parameters
    ----------
    cfg : AphiConfig
        The configuration as it will fly.
    """
    from aphi.sim.linearize import closed_loop_eigenvalues
    from aphi.sim.simulator import SimulationError

    lin, notes = stability_config(cfg)
    note = "".join("; " + n for n in notes)
    label = "the loop about hover is internally stable"
    fix = ("raise the damping of the axis it weighs on (idapbc.K_bar_R, tracker.K_d_pos), "
           "lower the stiffness (idapbc.K_p, tracker.K_p_pos), or with slow motors enable "
           "actuator_compensation")
    try:
        r = closed_loop_eigenvalues(lin)
    except (SimulationError, ValueError) as exc:
        return Check(label, False, f"the hover to linearize about was not reached: {exc}", fix)
    slow = complex(r["rate"][0])
    return Check(label, bool(r["stable"]),
                 f"spectral radius {r['spectral_radius']:.6f} per {r['dt'] * 1e3:g} ms; "
                 f"least stable mode {slow.real:+.3g} 1/s at {abs(slow.imag):.3g} rad/s, "
                 f"weighing most on {r['worst']}{note}", fix)


def check_config(cfg: AphiConfig) -> list[Check]:
    """Every check of this module on ``cfg`` (see the module docstring), in order."""
    rows = [_remark1(cfg)]
    if cfg.vehicle.rotors.enabled:
        rows += _rotor_checks(cfg)
    rows.append(_apparent_mass(cfg))
    rows += _noise_bounds(cfg)
    rows.append(loop_stability(cfg))
    return rows
