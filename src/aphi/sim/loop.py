"""The compiled multi-rate stepping loop (one implementation for one vehicle or a batch).

Per control period ``dt_control`` (zero-order hold, the paper's 1 kHz):

1. the state the controller sees: the true state plus the measurement noise (34) and a
   constant attitude-estimate error (``state_source = true``), or the UKF's estimate
   (``estimated``): an IMU sample of the true motion, a motion-capture pose when one is due
   (it reaches the filter ``latency`` later), and one filter step (:func:`ukf_step`),
2. the F/T sensor sample and pipeline when due (sensor rate; also between control steps),
3. the observers, from the last two measured states and the input held in between,
4. reference ``p_d(t)`` -> position tracker (73)-(76) (with optional integral action) ->
   ``eta*``, ``u_o``,
5. the wrench the controller uses, from the configured source: the true wrench (scheduled
   wrenches and the tool-tip contact, + noise (51)), the F/T pipeline, the Lyapunov observer
   or the momentum observer,
6. IDA-PBC (29) + pre-compensation (8) -> plant input ``u`` (with ``control.law = "indi"``
   the attitude torque is INDI's instead, :mod:`aphi.control.indi`, toward the same
   target); a singular attitude or a non-finite input stops that vehicle with a status
   code (nothing non-finite is applied);
   with the actuator model, ``u`` is allocated to rotor speeds (with saturation), the
   optional compensation of the motor lag leads them (:mod:`aphi.control.actuator_compensation`,
   on the ESC telemetry or the controller's motor model), and the motors' first-order
   dynamics produce the actual input,
7. log one row, then ``n_sub`` RK4 physics steps with ``u`` held.

Vehicles are independent: :func:`advance` spreads blocks of them over threads (the compiled
loop runs without the GIL); a run is resumable: the loop advances ``SimState`` in place from
its step counter up to ``k_end``.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Any

import numpy as np
from numba import njit

from aphi.model.frames import (
    attitude_is_regular,
)
from aphi.sim.disturbances import scheduled_wrench
from aphi.sim.integrator import FIRST_STAGE_ROW, rk4_step, true_wrench
from aphi.sim.log_row import (
    C_EABS,
    C_EACT,
    C_EDISS,
    C_EIN,
    C_FCONTACT,
    C_FNORMAL,
    C_PACT,
    C_PDISS,
    C_PEN,
    C_PIN,
    C_WEXT,
    C_WREF,
    C_WTIP,
    LOG_FIELDS,
    LOG_WIDTH,
    log_control_row,
    log_slices,
)
from aphi.sim.measure import accumulate_body_rate, ft_sample, measure_state
from aphi.sim.params import (
    NXS,
    STATUS_NONFINITE,
    STATUS_SINGULAR,
    WS_TRUE,
    Held,
    Plant,
    SimParams,
    SimState,
    energy_monitor,
    vehicle_plant,
)
from aphi.sim.scratch import LoopScratch
from aphi.sim.stages import _compensate, _rotor_commands, _schedule_gains, control_input
from aphi.sim.views import new_scratch, state_at, state_view, vehicle_at, vehicle_view

__all__ = [
    "LOG_FIELDS",
    "LOG_WIDTH",
    "advance",
    "log_slices",
    "threads",
    "warm_up_signatures",
]

_POOL_LOCK = threading.Lock()


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _advance_vehicle(V: SimParams, st: SimState, k_end: int, log: np.ndarray,
                     sc: LoopScratch) -> None:
    """Vehicle ``V`` from its step counter to ``k_end`` (``log``: its rows; ``sc``: its work
    arrays). It and every kernel it calls are compiled without numba's reference counting
    (``_nrt=False``): they allocate nothing and only work on arrays their caller owns, so
    counting references would only cost time (two thirds of a physics step). Whatever such a
    kernel calls is compiled the same way, so no kernel of the step may allocate
    (:mod:`aphi._kernels`). It has no Python entry point (``no_cpython_wrapper``: only
    :func:`_advance_range` calls it; unboxing records this wide costs seconds of compile)."""
    work, R, u_o = sc.work, sc.R, sc.u_o
    contact = V.contact
    plant = vehicle_plant(V)                # the physics and its energy monitor
    held = Held(st.u, u_o, st.omega_cmd)    # views: the step's held inputs as they change
    w_before = sc.w_before
    est = V.loop.est != 0                   # the IMU integrates the body rate
    x = st.x
    dt_c = V.loop.dt
    n_sub = V.loop.n_sub
    h = dt_c / n_sub
    ft_on, ft_div = V.ft.enabled != 0, V.ft.div
    log_every = V.loop.log_every
    while st.k[0] < k_end and st.status[0] == 0:
        k = st.k[0]
        t = k * dt_c
        if not attitude_is_regular(x[6:9]):
            st.status[0] = STATUS_SINGULAR
            break
        # 1. the state the controller sees
        code = measure_state(V, st, k, t, x, sc)
        if code != 0:
            st.status[0] = code
            break
        # 2. F/T sample at the control instant
        if ft_on and (k * n_sub) % ft_div == 0:
            ft_sample(V, st, t, x, R, sc.R_meas, sc.ftwork)
        # the true CoM wrench (scheduled wrenches and the tool-tip contact), for that source
        if V.loop.wrench_source == WS_TRUE:
            if contact.enabled != 0:
                true_wrench(plant, t, x, sc.w_ctrl, R, work[6:16, :6])
            else:                          # R: the true rotation, from measure_state
                scheduled_wrench(t, V.sched.rows, V.sched.table, R, sc.w_ctrl, sc.w_tip)
        # 3.-6. observers, tracker, wrench, IDA-PBC, allocation
        code = control_input(V, st, k, t, sc)
        if code != 0:
            st.status[0] = code
            break
        # 7. log (one control step in log_every)
        logged = k % log_every == 0 and k // log_every < log.shape[0]
        row = log[k // log_every if logged else 0]
        if logged:
            log_control_row(V, st, k, t, x, sc, row)
            row[C_EIN] = x[12]
            row[C_EDISS] = x[13]
            row[C_EABS] = x[14]
            row[C_WREF] = st.w_ref[0]
            row[C_EACT] = x[19]
        # physics with the input held; F/T samples that fall between control instants
        for s in range(n_sub):
            if s > 0 and ft_on and (k * n_sub + s) % ft_div == 0:
                ft_sample(V, st, t + s * h, x, R, sc.R_meas, sc.ftwork)
            if est:
                for j in range(3):
                    w_before[j] = x[9 + j]
            rk4_step(plant, t + s * h, h, x, held, work, R)
            if est:
                accumulate_body_rate(st, w_before, x[9:12], h)
            if s == 0 and logged:
                # the step's first RK4 stage is the true derivative at (t, x) under the held
                # input: the log row's wrench, contact and power columns
                first, k1 = work[FIRST_STAGE_ROW], work[0]
                for j in range(6):
                    row[C_WEXT + j] = first[j]
                    row[C_WTIP + j] = first[6 + j]    # scheduled + contact, at the tip
                for j in range(3):
                    row[C_FCONTACT + j] = first[12 + j]
                row[C_FNORMAL] = first[15]
                row[C_PEN] = first[16]
                row[C_PIN] = k1[12]
                row[C_PDISS] = k1[13]
                row[C_PACT] = k1[19]
        for j in range(NXS):
            if not np.isfinite(x[j]):
                st.status[0] = STATUS_NONFINITE
        st.k[0] = k + 1


@njit(cache=True, nogil=True)
def _advance_range(P: SimParams, S: SimState, first: int, stop: int, k_end: int,
                   log: np.ndarray) -> None:
    """Vehicles ``first .. stop - 1`` to control step ``k_end`` (without the GIL)."""
    for i in range(first, stop):
        _advance_vehicle(vehicle_view(P, S, i), state_view(S, i), k_end, log[i], new_scratch())


def warm_up_signatures(P: SimParams, S: SimState) -> list[tuple[Any, tuple[Any, ...]]]:
    """The kernels :mod:`aphi._warmup` compiles first for the built-in loop, each with the
    argument types the loop passes it (``kernel.compile(types)``): the control step's
    allocation, compensation and gain schedule, which the MuJoCo set reaches last, then the
    physics (the RK4 step, the true wrench, the F/T sample), which only this loop calls. The
    types are those of the same views made in Python (:func:`~aphi.sim.views.vehicle_at`,
    :func:`~aphi.sim.views.state_at`, the scratch's rows), so nothing else is compiled for
    them.

    Parameters
    ----------
    P : SimParams
        A batch's records (:func:`~aphi.sim.build.build_params`).
    S : SimState
        Its state (:func:`~aphi.sim.build.build_state`).
    """
    from numba import float64, int64, typeof

    from aphi._records import allocate

    V, st = vehicle_at(P, S, 0), state_at(S, 0)
    sc = LoopScratch(*(a[0] for a in allocate(LoopScratch, 1)))
    # vehicle_plant's record, built in Python (its kernel would compile an entry point; a
    # plant of other types would show as a second signature of rk4_step: tests/test_cli.py)
    plant = Plant(V.body, energy_monitor.py_func(V.ctrl), V.sched, V.contact, V.rotors)
    v, s, w, x, R = typeof(V), typeof(st), typeof(sc), typeof(st.x), typeof(sc.R)
    return [(_rotor_commands, (v, s, int64, float64, w)),
            (_compensate, (v, s, int64, float64, w)),
            (_schedule_gains, (v, s, w)),
            (rk4_step, (typeof(plant), float64, float64, x,
                        typeof(Held(st.u, sc.u_o, st.omega_cmd)), typeof(sc.work), R)),
            (true_wrench, (typeof(plant), float64, x, typeof(sc.w_ctrl), R,
                           typeof(sc.work[6:16, :6]))),
            (ft_sample, (v, s, float64, x, R, typeof(sc.R_meas), typeof(sc.ftwork)))]


def threads() -> int:
    """Threads the batch is spread over: ``NUMBA_NUM_THREADS`` or the CPU count."""
    import os

    return max(1, int(os.environ.get("NUMBA_NUM_THREADS") or os.cpu_count() or 1))


def advance(P: SimParams, S: SimState, k_end: int, log: np.ndarray) -> None:
    """Advance every vehicle of the batch to control step ``k_end``, the vehicles spread over
    :func:`threads` threads in contiguous blocks (the compiled loop releases the GIL; this
    takes the place of a ``prange`` loop, whose compilation with the records took half a
    minute)."""
    n = S.k.shape[0]
    n_threads = threads()
    nt = min(n_threads, n)
    if nt == 1:
        _advance_range(P, S, 0, n, k_end, log)
        return
    # a few blocks per thread, so vehicles that stop early do not leave a thread idle
    nb = min(n, 4 * nt)
    bounds = [round(j * n / nb) for j in range(nb + 1)]
    pool = _pool(n_threads)
    futures = []
    try:
        for j in range(nb):
            futures.append(pool.submit(_advance_range, P, S, bounds[j], bounds[j + 1], k_end,
                                       log))
        for f in futures:
            f.result()
    except BaseException:
        # (an interrupt): the blocks not started are dropped, the running ones (each bounded
        # by k_end) waited for, so no thread still writes into the caller's arrays after this
        for f in futures:
            f.cancel()
        wait(futures)
        raise


_POOL: list[tuple[int, int, ThreadPoolExecutor]] = []
"""``[(pid, threads, executor)]``: the threads :func:`advance` runs blocks on, kept between
calls (starting them at every call took a fifth of the design tool's short runs, profiled),
made anew in a forked child or when :func:`threads` changes."""


def _pool(n: int) -> ThreadPoolExecutor:
    import os

    with _POOL_LOCK:
        if not _POOL or _POOL[0][:2] != (os.getpid(), n):
            # the one replaced is dropped, not shut down (a call that holds it still submits
            # to it): its idle threads end when it is collected
            _POOL[:] = [(os.getpid(), n, ThreadPoolExecutor(max_workers=n,
                                                           thread_name_prefix="aphi-loop"))]
        return _POOL[0][2]
