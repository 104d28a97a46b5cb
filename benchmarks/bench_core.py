"""Benchmark of the core loop (not a test): controller calls/s and simulated s per wall s.

    python benchmarks/bench_core.py            # prints a table; numbers go into the README

Measures, after a warm-up that compiles (or loads) the kernels:
* IDA-PBC + pre-compensation kernel calls per second inside compiled code,
* the Python API ``IdaPbc.input`` calls per second (validation included),
* the hover-push case (one vehicle, 10 s, 1 kHz control, 2 kHz RK4 physics): simulated
  seconds per wall-clock second and physics steps per second,
* the same scenario batched over many vehicles: vehicle-steps (physics) per second,
* the cost per step of the F/T sensor model + pipeline and of each observer (compiled),
* hover-push with the F/T sensor in the loop and both observers running (``sensing="all"``),
* the UKF: one propagation (31 sigma points), one pose update, and the mean cost of a 1 kHz
  filter step with 120 Hz poses 10 steps late (each pose re-propagates 10 steps),
* hover-push on the realistic stack (rotor model + UKF state estimate): simulated s / wall s.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from numba import njit

from aphi import IdaPbc, load_config
from aphi.config import with_stack
from aphi.control.idapbc import CONTROLLER_TMP_ROWS, idapbc_plant_input
from aphi.control.tracker import SetPoint
from aphi.experiments.hover_push import case_configs, scenario
from aphi.sensing.ft_pipeline import (
    FTP_WIDTH,
    FtPipelineParams,
    butterworth_sos,
    ft_pipeline_step,
)
from aphi.sensing.observers import (
    Measured,
    ObserverParams,
    lyapunov_observer_update,
    momentum_observer_update,
)
from aphi.sensing.ukf import (
    UKF_WS_ROWS,
    Estimate,
    UkfBuffers,
    UkfParams,
    ukf_predict,
    ukf_step,
    ukf_update_pose,
    ukf_weights,
)
from aphi.sim import simulate, simulate_batch


@njit  # no cache: numba does not invalidate it when the package kernels it calls change
def _pipeline_loop(n, f, raw, R, z, st):
    for k in range(n):
        raw[0] = 1e-3 * (k % 7)
        ft_pipeline_step(f, raw, False, False, R, z, st)
    return st[30]


@njit  # no cache: numba does not invalidate it when the package kernels it calls change
def _observer_loop(n, which, obs, q0, qd0, q1, qd1, u, wq, w, tmp):
    for k in range(n):
        q1[3] = 1e-6 * (k % 5)
        if which == 0:
            lyapunov_observer_update(obs, Measured(q0, qd0), Measured(q1, qd1), u, 1e-3, wq, w,
                                     tmp)
        else:
            momentum_observer_update(obs, Measured(q0, qd0), Measured(q1, qd1), u, 1e-3, w, tmp)
    return w[0]


@njit  # no cache: numba does not invalidate it when the package kernels it calls change
def _controller_loop(n, c, q, q_dot, w, sp):
    comps = np.empty((5, 4))
    u = np.empty(4)
    tmp = np.empty((CONTROLLER_TMP_ROWS, 6))
    acc = 0.0
    for k in range(n):
        q[3] = 1e-6 * (k % 100)
        idapbc_plant_input(c, q, q_dot, w, sp, comps, u, tmp)
        acc += u[1]
    return acc


@njit  # no cache: numba does not invalidate it when the package kernels it calls change
def _ukf_loop(n, which, latency, uk, buf, imu, ws):
    bx, bP, bmeas = buf.x, buf.P, buf.meas
    B = bx.shape[0]
    acc = 0.0
    for k in range(n):
        if which == 0:
            ukf_predict(uk, Estimate(bx[0], bP[0]), imu, ws, Estimate(bx[1], bP[1]))
        elif which == 1:
            bx[1] = bx[0]
            bP[1] = bP[0]
            acc += ukf_update_pose(bx[1], bP[1], bmeas[0], uk.r, uk.w, ws)
        else:
            bmeas[k % B, 7] = 1.0 if k % 8 == 0 else 0.0      # 125 Hz poses
            acc += ukf_step(uk, buf, k, latency, imu, ws)
    return acc


def _ukf_args(latency):
    B = latency + 2
    bx, bP = np.zeros((B, 16)), np.zeros((B, 15, 15))
    bx[:, 2], bx[:, 6] = -1.0, 1.0
    bP[:] = np.diag(np.repeat([0.01, 0.05, 0.02, 0.1, 0.005], 3) ** 2)
    bmeas = np.zeros((B, 8))
    bmeas[:, 2], bmeas[:, 3] = -1.0, 1.0
    Q = np.repeat([1e-18, 2.5e-9, 9e-12, 1e-9, 1e-11], 3)
    uk = UkfParams(Q, np.repeat([5e-4, 2e-3], 3), ukf_weights(1.0, 2.0, 0.0), 9.81, 1e-3)
    return (uk, UkfBuffers(bx, bP, np.zeros((B, 6)), bmeas),
            np.array([0.0, 0, -9.81, 0, 0, 0]), np.zeros((UKF_WS_ROWS, 16)))


def _best(fn, repeats=5):
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    cfg = load_config("paper")
    ctrl = IdaPbc(cfg.vehicle, cfg.idapbc)
    rng = np.random.default_rng(0)
    q = np.r_[0, 0, -1, 0.1, -0.05, 0.2]
    q_dot = rng.normal(size=6) * 0.1
    w = np.r_[0.5, -0.2, 1.0, 0.01, 0.02, 0.0]
    eta_star = np.zeros(3)
    u_o = np.r_[cfg.vehicle.m * cfg.vehicle.g, 0, 0, 0]
    args = (ctrl.record, q.copy(), q_dot, w, SetPoint(eta_star, u_o))
    _controller_loop(10, *args)
    n = 1_000_000
    t_kernel = _best(lambda: _controller_loop(n, *args))
    n_py = 20_000
    t_py = _best(lambda: [ctrl.input(q, q_dot, w, eta_star, u_o) for _ in range(n_py)], 3)

    c = case_configs(cfg)["small"]
    sc = scenario(c)
    simulate(c, sc)
    t_run = _best(lambda: simulate(c, sc, chunk_s=100.0))
    dur = c.experiments.hover_push.duration_s
    phys_steps = round(dur * c.rates.physics_hz)

    rows = [
        ("IDA-PBC kernel calls/s (compiled)", f"{n / t_kernel:,.0f}"),
        ("IdaPbc.input calls/s (Python API)", f"{n_py / t_py:,.0f}"),
        (f"hover-push, 1 vehicle: simulated s / wall s ({dur:g} s run)", f"{dur / t_run:,.0f}"),
        ("hover-push, 1 vehicle: physics steps/s", f"{phys_steps / t_run:,.0f}"),
    ]
    for nv in (16, 128):
        cfgs = [c] * nv
        scs = [sc] * nv
        simulate_batch(cfgs[:2], scs[:2])
        t_b = _best(lambda cfgs=cfgs, scs=scs: simulate_batch(cfgs, scs, chunk_s=100.0), 3)
        rows.append((f"hover-push, {nv} vehicles batched: vehicle-steps/s",
                     f"{nv * phys_steps / t_b:,.0f}"))
    R = np.eye(3)
    tool = cfg.vehicle.tool
    sos, zi = butterworth_sos(2, 25.0, 1000.0)
    f = FtPipelineParams(sos, zi, 0.5, 0.5, 0.5, 0.05, 0.3, 0, 1e-3,
                         np.ascontiguousarray(tool.R_sensor_to_body, dtype=float),
                         np.asarray(tool.d_s_body_m, dtype=float), tool.d_l_body_m)
    pargs = (f, np.zeros(6), R, np.zeros((sos.shape[0], 2, 6)), np.zeros(FTP_WIDTH))
    _pipeline_loop(10, *pargs)
    t_p = _best(lambda: _pipeline_loop(n, *pargs))
    rows.append(("F/T pipeline step (filter, bias, frames): ns", f"{1e9 * t_p / n:,.0f}"))
    for which, name in ((0, "Lyapunov observer"), (1, "momentum observer")):
        obs = ObserverParams(1, np.full(6, 10.0), 1, np.full(6, 10.0), cfg.vehicle.m,
                             np.ascontiguousarray(cfg.vehicle.M_qr, dtype=float), cfg.vehicle.g)
        oargs = (which, obs, q.copy(), q_dot, q.copy(), q_dot, u_o, np.zeros(6), np.zeros(6),
                 np.empty((20, 6)))
        _observer_loop(10, *oargs)
        t_o = _best(lambda oargs=oargs: _observer_loop(n // 4, *oargs))
        rows.append((f"{name} update: ns", f"{1e9 * t_o / (n // 4):,.0f}"))
    sc_all = scenario(c)
    sc_all.sensing = "all"
    c_ft = c.model_copy(deep=True)
    c_ft.sensing.wrench_source = "ft_sensor"
    simulate(c_ft, sc_all)
    t_all = _best(lambda: simulate(c_ft, sc_all, chunk_s=100.0))
    rows.append(("hover-push, F/T in the loop + both observers: simulated s / wall s",
                 f"{dur / t_all:,.0f}"))
    for which, name in ((0, "UKF propagation (31 sigma points): ns"),
                        (1, "UKF pose update: ns"),
                        (2, "UKF step at 1 kHz, 125 Hz poses 10 steps late (mean): ns")):
        uargs = _ukf_args(10)
        _ukf_loop(10, which, 10, *uargs)
        m = 20_000
        t_u = _best(lambda which=which, uargs=uargs, m=m: _ukf_loop(m, which, 10, *uargs), 3)
        rows.append((name, f"{1e9 * t_u / m:,.0f}"))
    c_real = with_stack(c, "realistic")
    simulate(c_real, sc)
    t_real = _best(lambda: simulate(c_real, sc, chunk_s=100.0), 3)
    rows.append(("hover-push, realistic stack (rotors + UKF): simulated s / wall s",
                 f"{dur / t_real:,.0f}"))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value:>14}")


if __name__ == "__main__":
    main()
