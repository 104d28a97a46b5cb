"""Internal stability of the whole sampled-data loop: the eigenvalues of its linearization.

A transfer function from a wrench to the attitude can equal its target while a mode of the
loop grows: a pole that a zero cancels is invisible to it (issue 21: the inverse actuator model
differentiated along the target dynamics). The only check that sees every mode is the state
space: :func:`loop_jacobian` linearizes the map ``z_k -> z_{k+1}`` of one control period of the
compiled loop itself (plant, rotors and motors, the controller's motor model, the wrench slope's
filter, the tracker's integral, the telemetry's delay line, the observers) about hover, by
central differences, and :func:`closed_loop_eigenvalues` returns its eigenvalues. The loop is
internally stable about hover if and only if all of them lie inside the unit circle; each is
also given as a continuous-time rate ``ln(mu) / dt`` (1/s), negative real part: stable.

What is perturbed (the state ``z``): the plant ``[p, v, eta, omega]`` and, with the rotor model,
the rotor speeds; the controller's motor model ``omega_hat``; the tracker's integral and the
feed-forward's low-passed torque; the previous wrench and its filtered slope; the telemetry's
delay line and latest reading; the Lyapunov and momentum observers' estimates and the state
they saw last; the rotor-effectiveness estimate with its motor model and filters (its
allocation matrix follows from the estimate); the input held over the period (the observers
read it, and INDI's delivered torque is it on ideal actuators); INDI's filters. The energy
integrals (integrators without feedback, eigenvalue 1 by construction) and the counters are
not. The estimated-state stack (UKF) is not linearized here: run it with
``sensing.state_source = "true"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aphi.config.models import AphiConfig

__all__ = ["closed_loop_eigenvalues", "loop_jacobian", "spectral_radius"]

_PLANT = list(range(12))
_ROTORS = list(range(15, 19))
_FIELDS = ("omega_hat", "trk_int", "trk_ff", "w_prev", "w_rate", "telem_buf", "telem_meas",
           "obs_wq", "obs_w", "mom_w", "q_meas", "qd_meas", "fdi", "u", "law")


def _index(S: Any, rotors: bool) -> list[tuple[str, tuple[int, ...]]]:
    """``(field, index)`` of every state entry of vehicle 0 that is perturbed."""
    out: list[tuple[str, tuple[int, ...]]] = [("x", (0, j))
                                             for j in _PLANT + (_ROTORS if rotors else [])]
    for name in _FIELDS:
        arr = getattr(S, name)
        for idx in np.ndindex(arr.shape[1:]):
            out.append((name, (0, *idx)))
    return out


def loop_jacobian(cfg: AphiConfig, settle_s: float = 4.0, eps: float = 1e-6
                  ) -> tuple[np.ndarray, list[str], float]:
    """``(J, names, dt)``: the Jacobian of one control period of the loop of ``cfg`` about
    its hover (reached by flying ``settle_s`` seconds of hover first), the name of each state
    entry, and the control period (s). Entries the configuration does not use (carried over
    unchanged and read by nothing) are left out.

    Parameters
    ----------
    cfg : AphiConfig
        The configuration (the true state is used; see the module docstring).
    settle_s : float
        Hover flown before the linearization, so that the point is the equilibrium.
    eps : float
        Relative step of the central differences (absolute for entries near zero).
    """
    from aphi.config.explicit import set_path
    from aphi.sim.loop import advance
    from aphi.sim.simulator import LOG_WIDTH, Scenario, build_params, build_state

    cfg = cfg.model_copy(deep=True)
    if cfg.sensing.state_source != "true":
        set_path(cfg, "sensing.state_source", "true")
    dt = 1.0 / cfg.rates.control_hz
    k0 = round(settle_s * cfg.rates.control_hz)
    sc = Scenario.hover(cfg, settle_s + 10 * dt)
    sc.log_every = 10**9
    P = build_params([cfg], [sc])
    S = build_state([cfg], [sc], P)
    log = np.zeros((1, 0, LOG_WIDTH))
    advance(P, S, k0, log)
    if S.status[0] != 0:
        raise ValueError(f"the hover diverged before the linearization (status "
                         f"{int(S.status[0])}): the loop is not stable about hover")
    rotors = cfg.vehicle.rotors.enabled
    idx = _index(S, rotors)
    names = [f"{f}{list(i[1:])}" for f, i in idx]
    n = len(idx)
    # every perturbed copy of the state at once: vehicle 2c is entry c plus its step, 2c + 1
    # the same minus; one batch of 2n vehicles advanced one period (the vehicles of a batch
    # are independent: each column is what one vehicle advanced alone would give)
    Pb = build_params([cfg] * (2 * n), [sc] * (2 * n))
    Sb = type(S)(*[np.repeat(a, 2 * n, axis=0) for a in S])
    steps = np.empty(n)
    for c, (f, i) in enumerate(idx):
        z = float(getattr(S, f)[i])
        steps[c] = h = eps * max(1.0, abs(z))
        getattr(Sb, f)[(2 * c, *i[1:])] = z + h
        getattr(Sb, f)[(2 * c + 1, *i[1:])] = z - h
    advance(Pb, Sb, k0 + 1, np.zeros((2 * n, 0, LOG_WIDTH)))
    if np.any(Sb.status != 0):
        raise ValueError("a perturbed step failed; the perturbation is too large")
    after = np.array([getattr(Sb, f)[(slice(None), *i[1:])] for f, i in idx])  # (entry, vehicle)
    J = (after[:, 0::2] - after[:, 1::2]) / (2.0 * steps)
    # entries this configuration never uses (their own value carried over, nothing reads
    # them: telemetry without telemetry, the motor model without compensation) are not
    # part of its loop; their eigenvalue 1 would only hide the loop's own
    keep = np.ones(n, dtype=bool)
    for r in range(n):
        unit = np.zeros(n)
        unit[r] = 1.0
        if np.allclose(J[r], unit, rtol=0.0, atol=1e-8) and np.allclose(
                J[:, r], unit, rtol=0.0, atol=1e-8):
            keep[r] = False
    J = J[np.ix_(keep, keep)]
    return J, [nm for nm, k in zip(names, keep, strict=True) if k], dt


def closed_loop_eigenvalues(cfg: AphiConfig, settle_s: float = 4.0) -> dict[str, Any]:
    """The eigenvalues of :func:`loop_jacobian`: ``{"mu": discrete (complex), "rate":
    ln(mu)/dt (1/s), "spectral_radius": max |mu|, "stable": max |mu| < 1, "worst": the state
    entry that weighs most in the least stable mode}``."""
    J, names, dt = loop_jacobian(cfg, settle_s)
    mu, vec = np.linalg.eig(J)
    order = np.argsort(-np.abs(mu))
    mu, vec = mu[order], vec[:, order]
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.log(mu.astype(complex)) / dt
    radius = float(np.abs(mu[0]))
    return {"mu": mu, "rate": rate, "spectral_radius": radius, "stable": radius < 1.0,
            "worst": names[int(np.argmax(np.abs(vec[:, 0])))], "dt": dt}


def spectral_radius(cfg: AphiConfig, settle_s: float = 4.0) -> float:
    """``max |mu|`` of :func:`closed_loop_eigenvalues` (below 1: internally stable)."""
    return float(closed_loop_eigenvalues(cfg, settle_s)["spectral_radius"])
