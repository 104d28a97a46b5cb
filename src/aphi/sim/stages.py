"""Stages 3-6 of a control step, after the state the controller sees (:mod:`aphi.sim.measure`):
observers, reference and tracker, the controller's wrench, the scheduled gains, the control
law, the rotor commands and the set-point work; :func:`control_input` runs them in order for
every physics backend."""


from __future__ import annotations

import math

import numpy as np
from numba import njit

from aphi._kernels import copy_into
from aphi.control.actuator_compensation import (
    NONE,
    ROTOR_SPEED_FEEDBACK,
    SAT_COMP,
    SOURCE_TELEMETRY,
    Residual,
    effective_allocation,
    effectiveness_start,
    effectiveness_update,
    hold_command,
    model_rotor_speed,
    squared_speed_command,
)
from aphi.control.idapbc import controller_body, idapbc_plant_input
from aphi.control.impedance import (
    I_S,
    blend_gains,
    impedance_step,
    tank_actuator_port,
)
from aphi.control.tracker import (
    Reference,
    SetPoint,
    contact_torque_feedforward,
    position_tracker,
    tracker_integral,
)
from aphi.model.frames import (
    attitude_is_regular,
)
from aphi.model.plant import plant_acceleration
from aphi.model.port_hamiltonian import (
    desired_dissipation_power,
    desired_potential,
)
from aphi.model.rotors import allocate
from aphi.sensing.ft_health import (
    H_FALLBACK,
    ft_fallback_step,
)
from aphi.sensing.ft_pipeline import (
    FTP_COM,
)
from aphi.sensing.noise import (
    STREAM_TELEMETRY,
    STREAM_WRENCH,
    add_noise,
    gaussian,
)
from aphi.sensing.observers import (
    Measured,
    lyapunov_observer_update,
    momentum_observer_update,
)
from aphi.sim.integrator import actuator_port_power
from aphi.sim.law_dispatch import law_input, law_reads_motor_model
from aphi.sim.params import (
    LAW_IDAPBC,
    STATUS_NONFINITE,
    STATUS_SINGULAR,
    WS_FT,
    WS_MOMENTUM,
    WS_OBSERVER,
    SimParams,
    SimState,
    energy_monitor,
)
from aphi.sim.reference import reference_at, reference_state_at
from aphi.sim.scratch import COMP_ROWS, LoopScratch

__all__ = ["CONTROL_STAGES", "book_setpoint", "control_input", "control_law",
           "controller_wrench", "observe", "read_telemetry", "rotor_commands", "schedule_gains",
           "track"]

COMP_STEP_S = 1e-5
"""Step of the central difference of the control law along the predicted motion (s)."""



@njit(cache=True, _nrt=False, inline="always")
def _metered_port(V: SimParams, st: SimState, sc: LoopScratch, A: np.ndarray,
                  s0: np.ndarray, dt: float) -> None:
    """Book in the tank the actuator port of the coming period as the controller meters it:
    the delivered input ``A diag(e_hat) s`` with ``s`` the motor model's mean over the period
    (``s0`` now, ``omega_hat`` at its end), on the state and model it has."""
    ua = sc.comp[COMP_ROWS - 1, 0:4]
    for r in range(4):
        s0[r] = 0.5 * (s0[r] + st.omega_hat[r] * st.omega_hat[r])
    for r in range(4):
        acc = 0.0
        for c in range(4):
            acc += A[r, c] * s0[c]
        ua[r] = acc
    b = sc.w_tmp[0:3]
    for j in range(3):
        b[j] = sc.R_meas[j, 2]
    ctrl = V.ctrl
    p = actuator_port_power(controller_body(ctrl), energy_monitor(ctrl), sc.qm[3:6], st.u, ua,
                            sc.qdm, b)
    tank_actuator_port(V.imp, st.imp, p * dt)



@njit(cache=True, _nrt=False, inline="always")
def _telemetry_sample(V: SimParams, st: SimState, k: int) -> None:
    """ESC telemetry: remember the true rotor speeds of this control step; when a sample is
    due, read the ones of ``delay`` steps ago with white noise (held until the next)."""
    tp = V.telem
    L = st.telem_buf.shape[0]
    copy_into(st.telem_buf[k % L], st.x[15:19])
    if k % tp.div == 0:
        j = max(k - tp.delay, 0) % L
        for r in range(4):
            st.telem_meas[r] = st.telem_buf[j, r]
            if tp.noise > 0.0:
                st.telem_meas[r] += tp.noise * gaussian(st.rng, STREAM_TELEMETRY)


@njit(cache=True, _nrt=False, inline="always")
def _control_law(V: SimParams, sc: LoopScratch, q: np.ndarray, qd: np.ndarray, w: np.ndarray,
                 ref: Reference, tau_ff: np.ndarray, u: np.ndarray) -> bool:
    """The tracker and IDA-PBC + pre-compensation input ``u`` at ``(q, qd, w)`` with the
    reference ``ref`` and the feed-forward's torque ``tau_ff``, without touching the loop
    state (the set point and the components in the compensation's scratch rows 10-11 and
    14-18)."""
    cs, ctmp, ctrl, trk = sc.comp, sc.ctmp, V.ctrl, V.trk
    sp = SetPoint(cs[10, 0:3], cs[11, 0:4])
    if not position_tracker(trk, ctrl.m, ctrl.g, q, qd, ref, sp):
        return False
    if trk.ff != 0:
        contact_torque_feedforward(sp.eta_star, tau_ff, ctrl.K_p, ctmp[0:3, 0:3])
    return idapbc_plant_input(ctrl, q, qd, w, sp, cs[14:19, 0:4], u, ctmp)


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _compensate(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch
                ) -> bool:
    """The compensated rotor-speed command (:mod:`aphi.control.actuator_compensation`) into
    ``st.omega_cmd`` from the allocation ``st.omega_des``; False if something is not
    finite.

    ``ds_des/dt`` is the derivative of the *clipped* allocation of the whole control law
    along the vehicle's predicted actual motion: the plant's acceleration under the input the
    rotors deliver (``A Omega_hat^2`` of the model's or the telemetry's speeds) and the
    controller's wrench, the wrench along its (low-passed) slope, the reference along the
    segment it is on; a central difference at ``+- h``."""
    cs, qm, qdm, w = sc.comp, sc.qm, sc.qdm, sc.w_ctrl
    dt = V.loop.dt
    cp, ctrl, rot = V.comp, V.ctrl, V.rotors
    A, A_inv = st.alloc[0], st.alloc[1]      # with the effectiveness estimate, if any
    # the slope of the controller's wrench over the last period (low-passed if configured)
    wr = st.w_rate
    a = 1.0 if cp.tau_w <= 0.0 else dt / (cp.tau_w + dt)
    for j in range(6):
        slope = (w[j] - st.w_prev[j]) / dt if k > 0 else 0.0
        wr[j] += a * (slope - wr[j])
        st.w_prev[j] = w[j]
    # the rotor speeds the law works from: telemetry (feedback on it) or the motor model
    fb = (st.telem_meas if cp.source == SOURCE_TELEMETRY and cp.method == ROTOR_SPEED_FEEDBACK
          else st.omega_hat)
    # q_ddot of the plant under the input the rotors deliver
    ua, w2 = cs[8, 0:4], cs[5, 0:4]
    for r in range(4):
        w2[r] = fb[r] * fb[r]
    for r in range(4):
        acc = 0.0
        for c in range(4):
            acc += A[r, c] * w2[c]
        ua[r] = acc
    qdd = cs[6]
    # the controller's model of the body
    plant_acceleration(controller_body(ctrl), qdm, qm[3:6], ua, w,
                       cs[20:29, 0:3], sc.work[4:6], qdd)
    # the reference at t along the segment (or blend) it goes on with: one-sided at a corner
    p_ref, v_ref, a_ref = cs[12, 0:3], cs[12, 3:6], cs[13, 0:3]
    f0, f_rate = reference_state_at(t, V.ref.points[: V.ref.n], V.ref.blend, p_ref, v_ref,
                                    a_ref, True)
    h = COMP_STEP_S
    om_p, om_m, u_pm, tau_ff = cs[29, 0:4], cs[30, 0:4], cs[19, 0:4], cs[31, 0:3]
    ff_T = V.trk.ff_T
    for sgn in (1.0, -1.0):
        q, qd, ws = cs[0], cs[1], cs[2]
        for j in range(6):
            q[j] = qm[j] + sgn * h * qdm[j]
            qd[j] = qdm[j] + sgn * h * qdd[j]
            ws[j] = w[j] + sgn * h * wr[j]
        for j in range(3):              # the feed-forward's torque along its own low-pass
            tau_ff[j] = ws[3 + j] if ff_T[j] <= 0.0 else (
                st.trk_ff[j] + sgn * h * (w[3 + j] - st.trk_ff[j]) / (ff_T[j] + dt))
        for j in range(3):
            cs[9, j] = p_ref[j] + sgn * h * v_ref[j] + 0.5 * h * h * a_ref[j]
            cs[9, 3 + j] = v_ref[j] + sgn * h * a_ref[j]
        cs[13, 4] = f0 + sgn * h * f_rate
        if not attitude_is_regular(q[3:6]):
            return False
        ref = Reference(cs[9, 0:3], cs[9, 3:6], sc.a_ff, cs[13, 4])
        if not _control_law(V, sc, q, qd, ws, ref, tau_ff, u_pm):
            return False
        allocate(A_inv, u_pm, rot.w2_min, rot.w2_max, om_p if sgn > 0.0 else om_m,
                 sc.ctmp[0:3, 0:4])
    s_des, s_rate, cmd = cs[3, 0:4], cs[7, 0:4], cs[4, 0:4]
    for r in range(4):
        s_des[r] = st.omega_des[r] * st.omega_des[r]
        s_rate[r] = (om_p[r] * om_p[r] - om_m[r] * om_m[r]) / (2.0 * h)
    squared_speed_command(cp, s_des, s_rate, fb, math.sqrt(max(rot.w2_min, 1.0)), cmd)
    # through the allocation's priority saturation again, as the wrench A Omega |Omega|
    uc = cs[8, 0:4]
    for r in range(4):
        w2[r] = cmd[r] * abs(cmd[r])
        if not np.isfinite(w2[r]):
            return False
    for r in range(4):
        acc = 0.0
        for c in range(4):
            acc += A[r, c] * w2[c]
        uc[r] = acc
    if allocate(A_inv, uc, rot.w2_min, rot.w2_max, st.omega_cmd,
                sc.ctmp[0:3, 0:4]) != 0:
        st.sat[0] |= SAT_COMP
    copy_into(st.rotor_fb, fb)
    model_rotor_speed(st.omega_hat, st.omega_cmd, cp.tau_up, cp.tau_down, dt)
    return True


# The helpers above that take the vehicle's records are inlined too (_metered_port,
# _telemetry_sample, _control_law): a call copies every record into it. _compensate, the
# largest, is a call (once per control step, with the lag compensation only), compiled
# without a Python entry point: unboxing records this wide from Python objects costs seconds
# of compile per kernel, and only kernels call it.
# Each stage takes the vehicle's records, its state, the step and its time and the step's
# scratch, and returns a STATUS_* code (0: go on); :func:`control_input` runs them in order.
# The stages are inlined into the step (inline="always"): called, each would copy the
# records (some 130 arrays) at every step, which halved the hover loop's speed (measured with
# benchmarks/speed_guard.py: hover ratio 0.099 against 0.217 inlined). The bodies of the
# stages that only some stacks run (the rotor model's commands, the impedance schedule) are
# calls behind the stage's switch, as are _compensate, the UKF's step and the F/T sample:
# the configurations without them pay nothing, those with them one call per step, and the
# loop is smaller to compile (benchmarks/compile_profile.py builtin: 356 s against 459 s in
# numba's compiler, the two run at the same time). Speed guard, back to back with the
# parent commit: hover 0.2581 vs 0.2548, interaction 0.1358 vs 0.1377 (unchanged within
# the timing noise), realistic 0.0192 vs 0.0200 (the calls cost it 4 %).


@njit(cache=True, _nrt=False, inline="always")
def observe(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """3. The observers, from the previous measured state over the held input; then the
    measured state becomes the previous one."""
    qm, qdm, obs = sc.qm, sc.qdm, V.obs
    if k > 0:
        if obs.lyap != 0:
            lyapunov_observer_update(obs, Measured(st.q_meas, st.qd_meas), Measured(qm, qdm),
                                     st.u, V.loop.dt, st.obs_wq, st.obs_w, sc.otmp)
        if obs.mom != 0:
            momentum_observer_update(obs, Measured(st.q_meas, st.qd_meas), Measured(qm, qdm),
                                     st.u, V.loop.dt, st.mom_w, sc.otmp)
    copy_into(st.q_meas, qm)
    copy_into(st.qd_meas, qdm)
    return 0


@njit(cache=True, _nrt=False, inline="always")
def track(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """4. The reference at ``t`` and the position tracker: ``eta*`` and ``u_o`` into the
    scratch (a singular attitude stops the vehicle)."""
    qm, qdm, ctrl, trk = sc.qm, sc.qdm, V.ctrl, V.trk
    ref = V.ref.points[: V.ref.n]
    sc.f_press[0] = reference_at(t, ref, sc.p_d, sc.v_d, sc.w_tmp[0:3], V.ref.blend)
    tracker_integral(sc.p_d, qm[:3], trk.K_i, trk.i_max, V.loop.dt, st.trk_int, sc.a_ff)
    if not position_tracker(trk, ctrl.m, ctrl.g, qm, qdm,
                            Reference(sc.p_d, sc.v_d, sc.a_ff, sc.f_press[0]),
                            SetPoint(sc.eta_star, sc.u_o)):
        return STATUS_SINGULAR
    return 0


@njit(cache=True, _nrt=False, inline="always")
def controller_wrench(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """5. The wrench the controller uses, from the configured source, into ``sc.w_ctrl``
    (for the ``true`` source it holds the true CoM wrench on entry), and the tracker's
    contact-torque feed-forward on it."""
    dt_c, trk = V.loop.dt, V.trk
    source = V.loop.wrench_source
    if source == WS_FT:
        if V.fth.enabled != 0 and ft_fallback_step(V.fth, st.fth, st.ftp[FTP_COM:FTP_COM + 3],
                                                   st.obs_w[0:3], t, dt_c):
            copy_into(sc.w_ctrl, st.obs_w)          # the sensor is unhealthy: the observer
        else:
            copy_into(sc.w_ctrl, st.ftp[FTP_COM:FTP_COM + 6])
    elif source == WS_OBSERVER:
        copy_into(sc.w_ctrl, st.obs_w)
    elif source == WS_MOMENTUM:
        copy_into(sc.w_ctrl, st.mom_w)
    else:
        add_noise(st.rng, STREAM_WRENCH, V.noise.kind, V.noise.wrench, sc.w_ctrl)
    if trk.ff != 0:
        # the measured torque through the feed-forward's low-pass (as it is with ff_T = 0)
        for j in range(3):
            fa = 1.0 if trk.ff_T[j] <= 0.0 else dt_c / (trk.ff_T[j] + dt_c)
            st.trk_ff[j] += fa * (sc.w_ctrl[3 + j] - st.trk_ff[j])
        contact_torque_feedforward(sc.eta_star, st.trk_ff, V.ctrl.K_p, sc.otmp[0:3, 0:3])
    return 0


@njit(cache=True, _nrt=False, inline="always")
def schedule_gains(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """5b. Variable impedance and the energy tank: the gains of this step, written into the
    state's scheduled gains (``SimState.gains``, which ``V.ctrl`` views)."""
    if V.imp.mode != 0 or V.imp.tank != 0:
        _schedule_gains(V, st, sc)
    return 0


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _schedule_gains(V: SimParams, st: SimState, sc: LoopScratch) -> None:
    """:func:`schedule_gains` with the variable impedance or the tank on (a call)."""
    imp, ctrl = V.imp, V.ctrl
    b = sc.w_tmp[0:3]
    for j in range(3):
        b[j] = sc.R_meas[j, 2]
    p_diss = desired_dissipation_power(b, sc.qdm, ctrl.k_bar_T, ctrl.K_bar_R)
    if impedance_step(imp, st.imp, sc.w_ctrl[0:3], sc.qdm[3:6], sc.q_dot[3:6], p_diss,
                      V.loop.dt):
        blend_gains(imp, st.imp[I_S], ctrl.N, ctrl.N_inv, ctrl.K_bar_R, ctrl.K_R,
                    sc.otmp[0:3, 0:3])


@njit(cache=True, _nrt=False, inline="always")
def read_telemetry(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """5c. With the rotor model and ESC telemetry: this step's reading (delayed, quantized,
    noisy), which INDI and the lag compensation feed back."""
    if V.rotors.enabled != 0 and V.telem.enabled != 0:
        _telemetry_sample(V, st, k)
    return 0


@njit(cache=True, _nrt=False, inline="always")
def control_law(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """6. The controller, chosen here and only here (``control.law``): IDA-PBC (29) +
    pre-compensation (8) on the measured state into ``st.u``; another law
    (:mod:`aphi.control.laws`; INDI: its attitude torque, the thrust stays IDA-PBC's) then
    replaces what it computes, through the generated :func:`~aphi.sim.law_dispatch.law_input`."""
    ctrl = V.ctrl
    if not idapbc_plant_input(ctrl, sc.qm, sc.qdm, sc.w_ctrl, SetPoint(sc.eta_star, sc.u_o),
                              st.comps, st.u, sc.ctmp):
        return STATUS_NONFINITE
    if V.loop.law != LAW_IDAPBC and not law_input(V, st, k, sc):
        return STATUS_NONFINITE
    return 0


@njit(cache=True, _nrt=False, inline="always")
def rotor_commands(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """6b. With the rotor model: the effectiveness estimate, the allocation of ``st.u`` to
    rotor speeds (with saturation), the lag compensation, the motor model and the tank's
    metered actuator port (:func:`_rotor_commands`)."""
    if V.rotors.enabled == 0:
        return 0
    return _rotor_commands(V, st, k, t, sc)


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _rotor_commands(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """:func:`rotor_commands` with the rotor model on: a call (once per control step on the
    realistic stack), not inlined: the loop, smaller, compiles faster, and the realistic
    stack pays a few percent for the call (see the note above :func:`observe`)."""
    rot = V.rotors
    dt_c = V.loop.dt
    A, A_inv = st.alloc[0], st.alloc[1]
    s0 = sc.comp[COMP_ROWS - 2, 0:4]       # the motor model's s = Omega^2 now
    if V.imp.act != 0:
        for r in range(4):
            s0[r] = st.omega_hat[r] * st.omega_hat[r]
    if V.comp.fdi != 0:
        # rotor effectiveness from the momentum observer's residual over the last period;
        # the allocation below works with A diag(e_hat)
        if k > 0:
            b = sc.w_tmp[0:3]
            for j in range(3):
                b[j] = sc.R_meas[j, 2]
            on_observer = V.fth.enabled != 0 and st.fth[H_FALLBACK] != 0.0
            effectiveness_update(V.comp, rot, V.obs.K, st.fdi,
                                 Residual(st.u, st.mom_w, sc.w_ctrl, b), on_observer,
                                 sc.comp[0:6, 0:5])
            effective_allocation(rot.A_ctrl, rot.A_ctrl_inv, st.fdi, A, A_inv)
        else:
            effectiveness_start(st.fdi, st.u, sc.w_ctrl)
    if V.comp.method == NONE:
        st.sat[0] = allocate(A_inv, st.u, rot.w2_min, rot.w2_max, st.omega_cmd,
                             sc.ctmp[0:3, 0:4])
        copy_into(st.omega_des, st.omega_cmd)
    else:
        st.sat[0] = allocate(A_inv, st.u, rot.w2_min, rot.w2_max, st.omega_des,
                             sc.ctmp[0:3, 0:4])
        if not _compensate(V, st, k, t, sc):
            return STATUS_NONFINITE
    if V.comp.fdi != 0:
        hold_command(st.fdi, st.omega_cmd)
    if V.comp.method == NONE and (V.imp.act != 0 or law_reads_motor_model(V.loop.law)):
        # the motor model under the command (the compensation advances it itself): the
        # tank's metered port and a law's delivered torque (INDI's) at the next step use it
        model_rotor_speed(st.omega_hat, st.omega_cmd, V.comp.tau_up, V.comp.tau_down, dt_c)
    if V.imp.act != 0:
        # the actuator port over the coming period, metered from the motor model, into
        # the tank
        _metered_port(V, st, sc, A, s0, dt_c)
    return 0


@njit(cache=True, _nrt=False, inline="always")
def book_setpoint(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """7. ``H_d`` jumps when the set point moves: book that work (gravity terms cancel); the
    new set point and high-level input are held."""
    if k > 0:
        ctrl, g = V.ctrl, V.body.g
        st.w_ref[0] += (desired_potential(sc.q, sc.eta_star, ctrl.m_d, g, ctrl.K_p)
                        - desired_potential(sc.q, st.eta_star, ctrl.m_d, g, ctrl.K_p))
    copy_into(st.eta_star, sc.eta_star)
    copy_into(st.u_o, sc.u_o)
    return 0


CONTROL_STAGES = (observe, track, controller_wrench, schedule_gains, read_telemetry,
                  control_law, rotor_commands, book_setpoint)
"""The stages of :func:`control_input`, in the order it runs them."""


@njit(cache=True, _nrt=False, inline="always")
def control_input(V: SimParams, st: SimState, k: int, t: float, sc: LoopScratch) -> int:
    """The control step after :func:`~aphi.sim.measure.measure_state` and the F/T sample,
    for any physics backend: :data:`CONTROL_STAGES` in order, stopping at the first that
    returns a STATUS_* code (nothing non-finite is written to ``st.u`` then)."""
    code = observe(V, st, k, t, sc)
    if code == 0:
        code = track(V, st, k, t, sc)
    if code == 0:
        code = controller_wrench(V, st, k, t, sc)
    if code == 0:
        code = schedule_gains(V, st, k, t, sc)
    if code == 0:
        code = read_telemetry(V, st, k, t, sc)
    if code == 0:
        code = control_law(V, st, k, t, sc)
    if code == 0:
        code = rotor_commands(V, st, k, t, sc)
    if code == 0:
        code = book_setpoint(V, st, k, t, sc)
    return code
