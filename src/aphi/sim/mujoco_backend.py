"""MuJoCo as the physics engine of the contact experiments (cross-check of the built-in model).

The quadrotor is a free body (mass ``m``, inertia ``M_qr``) driven through ``xfrc_applied`` by
the built-in loop's own compiled control step (state measurement or UKF, observers, tracker,
IDA-PBC, rotor allocation; :func:`simulate_mujoco`); the scenario's scheduled wrenches are
applied through ``xfrc_applied`` too (the part at the tool tip on the tool, so that it passes
through the F/T sensor). The tool is a thin capsule on a massless child body (1e-6 kg) whose
origin is the sensor origin ``P_S``, with a MuJoCo force/torque sensor at a site in the sensor
frame ``F_S``, and a sphere of radius :data:`TIP_RADIUS_M` centred on the tool tip; only the
sphere collides.

Ceiling geometry. The ceiling is a MuJoCo plane on a mocap body, placed before every physics
step on the tangent of the profile ``z_c(x)`` under the tool tip and moved back by the sphere's
radius, so that the sphere touches the plane exactly when the tip point touches the profile:
the penetration MuJoCo computes is the built-in model's ``delta`` (the distance of the tip to
the tangent line, along its normal) and the tip is a point in both engines. Sphere-plane
contact is one analytic contact that cannot switch between facets (a capsule on a heightfield
flickered between triangles). The plane stays fixed during a step; the tip moves
``v h`` (30 um at 0.12 m/s and 4 kHz) within it, so the curvature the plane misses is second
order. Where an end face of the ceiling solid is nearer to a tip inside it than the underside,
the plane goes on that face, as the built-in model's normal does. Off the profile the plane is
moved far away (no ceiling, as in the built-in model).

Contact parameters (:func:`mujoco_contact_parameters`). With a constant impedance ``d``
(``solimp``) MuJoCo's normal force of an active contact is
``f = -(r'' + b_ref r' + k_ref r) / R`` with ``R = (1 - d) / d A_hat`` (``A_hat`` MuJoCo's
approximation of the contact's inverse inertia, from ``body_invweight0``), and
``b_ref = b / d``, ``k_ref = k / d`` for the direct form ``solref = (-k, -b)``: a spring
``k / ((1 - d) A_hat)``, a damper ``b / ((1 - d) A_hat)`` and an inertance ``1 / R``. So
``k = k_c (1 - d) A_hat`` gives the built-in stiffness exactly, and statics agree exactly
whatever ``d``. The built-in Hunt-Crossley damping ``k_c lambda delta`` grows with the
penetration, a MuJoCo contact's is one constant: with ``contact.mujoco_damping = "depth"``
(the default) it is rewritten before every physics step from the tip's depth
(:func:`depth_damping_solref`), with ``"reference_depth"`` it is the constant matched at the
depth of the reference normal force (``c = lambda f_ref``). What cannot be matched: MuJoCo's
friction is a soft constraint inside an elliptic cone (viscous below the cone, slope
``mu f_ref / v_s`` set through ``solreffriction`` with ``v_s`` =
``contact.mujoco_stiction_velocity_mps``, not the built-in ``v_eps``, whose slope also scales
with ``f_n``); MuJoCo's no-slip solver (``contact.mujoco_noslip_iterations``, on by default)
makes its stiction effectively rigid, stickier than the built-in regularized law, instead of
creeping faster than it; and the inertance ``1 / R`` (about ``d`` of the effective mass) has
no counterpart.

Frames: MuJoCo's world is z-up, ``W_mj = diag(1, -1, -1) W_ned`` (a rotation by pi about x);
the body frame is the same forward-right-down frame in both. MuJoCo's force sensor reports
the force the parent exerts on the child (the robot on the tool); aphi's convention is the
tool on the robot, hence a sign flip. The sensor imperfections (noise, drifting offset,
saturation) of :mod:`aphi.sensing.ft_sensor` are applied to MuJoCo's ideal reading.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from aphi.config.models import AphiConfig
from aphi.model.frames import quat_rotation
from aphi.model.rotors import Rotors, faulted_motor_derivative, faulted_rotor_wrench
from aphi.sensing.ft_frames import sensor_to_body_aligned, sensor_to_com, sensor_to_tip
from aphi.sensing.ft_sensor import ft_sensor_imperfections
from aphi.sim.contact import ceiling_contact_geometry
from aphi.sim.disturbances import Schedule, scheduled_wrench
from aphi.sim.log import SimLog
from aphi.sim.log_row import (
    C_FCONTACT,
    C_FNORMAL,
    C_PEN,
    C_WEXT,
    C_WTIP,
    LOG_WIDTH,
    log_control_row,
)
from aphi.sim.measure import accumulate_body_rate, ft_process_sample, measure_state
from aphi.sim.mujoco_model import (
    TIP_RADIUS_M,
    C,
    MujocoContact,
    _set_contact,
    build_mjcf,
    depth_damping_solref,
    mujoco_contact_parameters,
    place_ceiling,
)
from aphi.sim.params import SimParams, SimState
from aphi.sim.scratch import LoopScratch
from aphi.sim.simulator import (
    STATUS_TEXT,
    Scenario,
    SimulationError,
    build_params,
    build_state,
    check_run_size,
)
from aphi.sim.stages import control_input
from aphi.sim.views import new_scratch, state_at, vehicle_at

__all__ = ["TIP_RADIUS_M", "MujocoContact", "build_mjcf", "check_mujoco_config",
           "depth_damping_solref", "mujoco_contact_parameters", "place_ceiling",
           "simulate_mujoco"]


@njit(cache=True, _nrt=False)
def _cross_add(a: np.ndarray, b: np.ndarray, out: np.ndarray, sign: float) -> None:
    """``out += sign * (a x b)``."""
    out[0] += sign * (a[1] * b[2] - a[2] * b[1])
    out[1] += sign * (a[2] * b[0] - a[0] * b[2])
    out[2] += sign * (a[0] * b[1] - a[1] * b[0])


PHYSICS_WORK_ROWS = 8


class ToolArms(NamedTuple):
    """The tool's lever arms from the CoM (body frame, m)."""

    r_tip: np.ndarray   # (3,) the tool tip
    d_tool: np.ndarray  # (3,) the tool's origin, the F/T sensor's point P_S


class Applied(NamedTuple):
    """MuJoCo's applied wrenches (``xfrc_applied`` rows, world, z up) of the quad and the
    tool."""

    quad: np.ndarray  # (6,) at the quad's CoM
    tool: np.ndarray  # (6,) at the tool's origin


@njit(cache=True, _nrt=False)
def physics_step_inputs(u: np.ndarray, qpos: np.ndarray, t_mid: float, sched: Schedule,
                        arms: ToolArms, out: Applied, p_tip_ned: np.ndarray, work: np.ndarray
                        ) -> None:
    """MuJoCo's applied wrenches ``out`` (world, z up) for one physics step: the input ``u``
    ``[thrust, tau body]`` and the scheduled wrenches ``sched`` at ``t_mid`` on the quad at
    its CoM, except their part at the tool tip, which goes on the tool (at its origin ``P_S``)
    so that it passes through the F/T sensor; and the tool tip's position ``p_tip_ned`` (NED).
    ``work``: (:data:`PHYSICS_WORK_ROWS`, 6) scratch."""
    sched_rows, sched_table = sched.rows, sched.table
    r_tip, d_tool = arms.r_tip, arms.d_tool
    xfrc_quad, xfrc_tool = out.quad, out.tool
    R, Rm = work[0:3, 0:3], work[0:3, 3:6]
    w, tip = work[3], work[4]
    f, tau = work[5, 0:3], work[5, 3:6]
    arm, tmp = work[6, 0:3], work[6, 3:6]
    quat_rotation(qpos[3:7], Rm)                         # body -> MuJoCo world
    for j in range(3):                                   # body -> NED: R = C Rm
        R[0, j] = Rm[0, j]
        R[1, j] = -Rm[1, j]
        R[2, j] = -Rm[2, j]
    for i in range(3):
        f[i] = -u[0] * R[i, 2]
        tau[i] = u[1 + i]
        p_tip_ned[i] = R[i, 0] * r_tip[0] + R[i, 1] * r_tip[1] + R[i, 2] * r_tip[2]
    p_tip_ned[0] += qpos[0]
    p_tip_ned[1] -= qpos[1]
    p_tip_ned[2] -= qpos[2]
    xfrc_tool[:] = 0.0
    if sched_rows.shape[0] > 0:
        scheduled_wrench(t_mid, sched_rows, sched_table, R, w, tip)
        for i in range(3):
            arm[i] = R[i, 0] * r_tip[0] + R[i, 1] * r_tip[1] + R[i, 2] * r_tip[2]
            tmp[i] = tip[3 + i]
        _cross_add(arm, tip[0:3], tmp, 1.0)              # tip part about the CoM, world
        for i in range(3):
            f[i] += w[i] - tip[i]
            tau[i] += w[3 + i] - (R[0, i] * tmp[0] + R[1, i] * tmp[1] + R[2, i] * tmp[2])
        for i in range(3):
            arm[i] = R[i, 0] * d_tool[0] + R[i, 1] * d_tool[1] + R[i, 2] * d_tool[2]
            tmp[i] = tip[3 + i]
        _cross_add(arm, tip[0:3], tmp, 1.0)              # tip part about P_S, world
        for i in range(3):
            sign = 1.0 if i == 0 else -1.0
            xfrc_tool[i] = sign * tip[i]
            xfrc_tool[3 + i] = sign * tmp[i]
    for i in range(3):
        sign = 1.0 if i == 0 else -1.0
        xfrc_quad[i] = sign * f[i]
        xfrc_quad[3 + i] = sign * (R[i, 0] * tau[0] + R[i, 1] * tau[1] + R[i, 2] * tau[2])


def _entry(kernel: Any, *args: Any) -> Any:
    """``kernel``'s compiled entry point for the types of ``args`` (loaded from the cache or
    compiled now). Called directly, it skips the dispatcher's typing of every argument on
    every call, which for a record (a named tuple of arrays) costs 4-8 times the call itself
    (about 30 us for ``SimParams``, 14 us for ``SimState`` against 7 and 4 us): a MuJoCo run
    makes one such call per control step (:func:`mujoco_control_step`; one per stage made a
    ceiling run about a tenth slower) and two per physics step. Only call it with
    arguments of those types (here: the same records, and numbers of the same kind)."""
    return kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))


class MujocoReading(NamedTuple):
    """What MuJoCo gives a control step (:func:`mujoco_control_step`), and its scratch."""

    sensordata: np.ndarray  # data.sensordata: the F/T site's [force, torque], robot on tool
    contact: np.ndarray     # (3,) [in contact (0/1), total f_n (N), deepest penetration (m)]
    work: np.ndarray        # (4, 6) scratch


@njit(cache=True, _nrt=False)
def mujoco_control_step(V: SimParams, st: SimState, k: int, sc: LoopScratch,
                        reading: MujocoReading, row: np.ndarray) -> int:
    """The built-in loop's control step ``k`` on MuJoCo's state ``st.x`` (NED, as the
    loop's): the state the controller sees (:func:`measure_state`), the F/T sample from
    MuJoCo's reading with the sensor's imperfections and the pipeline
    (:func:`ft_process_sample`), the true wrench for that source, the control input
    (:func:`control_input`) and the log row ``row`` (the shared columns and the wrench and
    contact ones). Returns the loop's status code (0: go on). One call per control step
    instead of one per stage: each call from Python passes the records."""
    t = k * V.loop.dt
    x = st.x
    code = measure_state(V, st, k, t, x, sc)
    if code != 0:
        return code
    ft = V.ft
    sensordata, contact, w = reading.sensordata, reading.contact, reading.work
    w_ideal, ws, w_true, tip = w[0], w[1], w[2], w[3]
    # MuJoCo's reading is the robot on the tool; aphi reports the tool on the robot
    for j in range(6):
        w_ideal[j] = -sensordata[j]
    sensor_to_body_aligned(ft.R_SB, w_ideal, ws)
    sensor_to_com(sc.R, ft.d_s, ws, w_true)
    if ft.enabled != 0:
        raw = st.ft_meas
        for j in range(6):
            raw[j] = w_ideal[j]
        sat = ft_sensor_imperfections(ft.noise, ft.drift, ft.range, V.loop.dt, st.ft_bias,
                                      st.rng, raw)
        ft_process_sample(V, st, t, sat, contact[0] > 0.0, sc.R_meas)
    for j in range(6):
        sc.w_ctrl[j] = w_true[j]                 # the true wrench, for that source
    code = control_input(V, st, k, t, sc)
    if code != 0:
        return code
    log_control_row(V, st, k, t, x, sc, row)
    sensor_to_tip(sc.R, ft.d_l, ws, tip)
    for j in range(6):
        row[C_WEXT + j] = w_true[j]
        row[C_WTIP + j] = tip[j]
    for j in range(3):
        row[C_FCONTACT + j] = tip[j]
    row[C_FNORMAL] = contact[1]
    row[C_PEN] = contact[2]
    return 0


def check_mujoco_config(cfg: AphiConfig) -> None:
    """ValueError unless ``cfg`` can run on the MuJoCo backend (checked before a run)."""
    if abs(cfg.sensing.ft_sensor.rate_hz - cfg.rates.control_hz) > 1e-9:
        raise ValueError("the MuJoCo backend reads the F/T sensor at the control rate: "
                         f"sensing.ft_sensor.rate_hz ({cfg.sensing.ft_sensor.rate_hz:g}) must "
                         f"equal rates.control_hz ({cfg.rates.control_hz:g})")


def simulate_mujoco(cfg: AphiConfig, scenario: Scenario) -> SimLog:
    """Run one vehicle with MuJoCo physics; returns a :class:`SimLog` like the built-in loop
    (energy columns are NaN: MuJoCo's contact dissipation is not booked).

    Each control step calls the built-in loop's own compiled steps, :func:`measure_state`
    (noise or UKF estimate), :func:`control_input` (observers, tracker, IDA-PBC,
    allocation) and :func:`log_control_row`, on the state, acceleration and F/T reading
    MuJoCo gives; so every sensing option, the estimator and the rotor model run here too.
    The F/T sensor is read at the control rate. The input is applied through
    ``xfrc_applied`` as a world-frame force and torque held over the control period; with
    the rotor model it is ``A Omega^2`` of the motor states, which are integrated alongside
    (RK4 of the same first-order model) at the physics rate."""
    import mujoco

    check_mujoco_config(cfg)
    check_run_size([cfg], [scenario])
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    # MuJoCo's warnings go to the run (SimLog.warnings), not to a MUJOCO_LOG.TXT in the
    # working folder
    mujoco.set_mju_user_warning(messages.append)
    try:
        out = _run(cfg, scenario)
    finally:
        mujoco.set_mju_user_warning(previous)
    out.warnings[:0] = messages
    if out.status != "ok":
        raise SimulationError(f"MuJoCo run stopped at t = {out.t[-1] if len(out) else 0.0:.3f}"
                              f" s: {out.status}", out)
    return out


def _run(cfg: AphiConfig, scenario: Scenario) -> SimLog:
    import mujoco

    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg, scenario))
    mc = _set_contact(model, cfg)
    model.opt.noslip_iterations = int(cfg.contact.mujoco_noslip_iterations)
    depth_damping = mc is not None and cfg.contact.mujoco_damping == "depth"
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    quad = model.body("quad").id
    tool_body = model.body("tool").id
    tool_geom = model.geom("tip").id
    ceiling_geom = model.geom("ceiling").id if scenario.ceiling is not None else -1
    mocap = int(model.body_mocapid[model.body("ceiling").id]) if ceiling_geom >= 0 else -1
    profile = np.ascontiguousarray(scenario.ceiling if scenario.ceiling is not None
                                   else np.zeros((0, 2)), dtype=float)
    r_tip = np.asarray(cfg.vehicle.tool.tip_body_m, dtype=float)
    d_tool = r_tip - np.asarray(cfg.vehicle.tool.d_s_body_m, dtype=float)
    arms = ToolArms(r_tip, d_tool)

    P = build_params([cfg], [scenario])
    S = build_state([cfg], [scenario], P)
    V, st = vehicle_at(P, S, 0), state_at(S, 0)
    sc = new_scratch()
    x = st.x
    rot = V.rotors
    dt_c = 1.0 / cfg.rates.control_hz
    n_sub = cfg.rates.substeps
    h = dt_c / n_sub
    n = round(scenario.duration_s * cfg.rates.control_hz) + 1
    log = np.full((n, LOG_WIDTH), np.nan)
    # contact.mujoco_damping = "depth": the damping rewritten from the depth before every step
    depth_damping = depth_damping and mocap >= 0
    damping_per_m = (depth_damping_solref(cfg.contact, mc, 1.0)
                     if depth_damping and mc is not None else 0.0)
    no_pair = np.zeros(2)
    buf = MujocoBuffers(
        data.qpos, data.qvel, Applied(data.xfrc_applied[quad], data.xfrc_applied[tool_body]),
        data.mocap_pos[mocap] if mocap >= 0 else np.zeros(3),
        data.mocap_quat[mocap] if mocap >= 0 else np.zeros(4),
        model.pair_solref[0] if model.npair > 0 else no_pair, mocap >= 0,
        float(V.contact.t_off), depth_damping, damping_per_m, profile, np.empty(4), np.empty(3),
        np.empty(3), np.empty((PHYSICS_WORK_ROWS, 6)), np.empty((5, 4)))
    finite = True
    # the kernels' entry points for these records' types (their calls below pass the same)
    contact = np.zeros(3)
    reading = MujocoReading(data.sensordata, contact, np.empty((4, 6)))
    step = _entry(mujoco_control_step, V, st, 0, sc, reading, log[0])
    before = _entry(before_mujoco_step, rot, V.sched, arms, st.u, x[15:19], 0.0, h, buf)
    after = _entry(after_mujoco_step, rot, st, 0.0, h, buf)
    status = "ok"
    rows = 0
    for k in range(n):
        t = k * dt_c
        # positions, contacts and the F/T reading at the current state (mj_step leaves
        # them at the start of its last step)
        if k > 0:
            mujoco.mj_forward(model, data)
        Rmj = data.xmat[quad].reshape(3, 3)
        R = C @ Rmj
        x[0:3] = C @ data.qpos[:3]
        x[3:6] = C @ data.qvel[:3]
        x[6:9] = [math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                  math.atan2(R[1, 0], R[0, 0])]
        x[9:12] = data.qvel[3:6]
        n_contact, fn, depth = _contact_summary(model, data, tool_geom, ceiling_geom)
        contact[0], contact[1], contact[2] = float(n_contact > 0), fn, depth
        code = step(V, st, k, sc, reading, log[k])
        if code != 0:
            status = STATUS_TEXT[code]
            break
        rows = k + 1
        # apply the input (world-frame force and torque at the CoM) and step the physics
        for j in range(n_sub):
            t_phys = t + j * h
            before(rot, V.sched, arms, st.u, x[15:19], t_phys, h, buf)
            mujoco.mj_step(model, data)
            finite = after(rot, st, t_phys, h, buf)
        if not finite:
            status = "MuJoCo state became non-finite"
            break
    out = SimLog(log if rows == n else log[:rows].copy(), status=status)
    for i, w in enumerate(data.warning):
        if w.number > 0:
            out.warnings.append(f"MuJoCo warning {mujoco.mjtWarning(i).name}: {w.number} "
                                f"times (last info {w.lastinfo})")
    return out


@njit(cache=True, _nrt=False)
def _motor_rk4(omega: np.ndarray, cmd: np.ndarray, rot: Rotors, t: float, h: float,
               k: np.ndarray) -> None:
    """One RK4 step of the motor model (:func:`faulted_motor_derivative`: stuck rotors
    frozen) from ``t`` (``k``: (5, 4) scratch)."""
    up, down, f, n = rot.tau_up, rot.tau_down, rot.faults, rot.n_faults
    faulted_motor_derivative(omega, cmd, up, down, f, n, t, k[0])
    for i in range(4):
        k[4, i] = omega[i] + 0.5 * h * k[0, i]
    faulted_motor_derivative(k[4], cmd, up, down, f, n, t + 0.5 * h, k[1])
    for i in range(4):
        k[4, i] = omega[i] + 0.5 * h * k[1, i]
    faulted_motor_derivative(k[4], cmd, up, down, f, n, t + 0.5 * h, k[2])
    for i in range(4):
        k[4, i] = omega[i] + h * k[2, i]
    faulted_motor_derivative(k[4], cmd, up, down, f, n, t + h, k[3])
    for i in range(4):
        omega[i] += h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


class MujocoBuffers(NamedTuple):
    """Views of the MuJoCo model's and data's arrays a physics step reads and writes (their
    memory is fixed for the life of ``MjModel`` / ``MjData``) and the run's work arrays."""

    qpos: np.ndarray        # (7,) data.qpos
    qvel: np.ndarray        # (6,) data.qvel
    applied: Applied        # data.xfrc_applied rows of the quad and the tool
    mocap_pos: np.ndarray   # (3,) the ceiling's mocap body (unused without a ceiling)
    mocap_quat: np.ndarray  # (4,)
    solref: np.ndarray      # (2,) model.pair_solref[0] (unused without a ceiling)
    ceiling: bool           # the scenario has a ceiling (and MuJoCo its plane)
    t_off: float            # s: the ceiling is removed from then on
    depth_damping: bool     # contact.mujoco_damping = "depth"
    damping_per_m: float    # with it: the damping entry of solref per m of depth
    profile: np.ndarray     # (P, 2) the ceiling profile
    u_now: np.ndarray       # (4,) the input over the step
    x_h: np.ndarray         # (3,) the tool tip (NED)
    w_before: np.ndarray    # (3,) the body rate before the step
    work: np.ndarray        # (PHYSICS_WORK_ROWS, 6)
    k_motor: np.ndarray     # (5, 4) the motor RK4's stages


@njit(cache=True, _nrt=False)
def before_mujoco_step(rot: Rotors, sched: Schedule, arms: ToolArms, u_held: np.ndarray,
                       omega: np.ndarray, t: float, h: float, b: MujocoBuffers) -> None:
    """Everything MuJoCo needs for the physics step ``[t, t + h]``: the applied wrenches
    (:func:`physics_step_inputs`; the input ``A Omega^2`` of the motor states ``omega`` with
    the rotor model on, else the held input ``u_held``), the ceiling plane under the tool tip
    (:func:`place_ceiling`; an empty profile from ``b.t_off`` on, the ceiling removed) and, with
    ``b.depth_damping``, the contact's damping for the tip's depth
    (:func:`depth_damping_solref` is linear in the depth: its value at 1 m times the depth).
    """
    if rot.enabled != 0:
        faulted_rotor_wrench(rot.A, rot.faults, rot.n_faults, t, omega, b.u_now)
    else:
        for i in range(4):
            b.u_now[i] = u_held[i]
    # the scheduled wrenches at mid-step: xfrc_applied is held over the step
    physics_step_inputs(b.u_now, b.qpos, t + 0.5 * h, sched, arms, b.applied, b.x_h, b.work)
    for i in range(3):
        b.w_before[i] = b.qvel[3 + i]
    if not b.ceiling:
        return
    # a removed ceiling (contact.removed_at_s): an empty profile, the plane far away
    active = b.profile if t < b.t_off else b.profile[:0]
    place_ceiling(active, b.x_h, TIP_RADIUS_M, b.mocap_pos, b.mocap_quat)
    if b.depth_damping:
        inside, delta, _, _ = ceiling_contact_geometry(active, active.shape[0], b.x_h[0],
                                                       b.x_h[2])
        b.solref[1] = b.damping_per_m * (max(delta, 0.0) if inside else 0.0)


@njit(cache=True, _nrt=False)
def after_mujoco_step(rot: Rotors, st: SimState, t: float, h: float, b: MujocoBuffers
                      ) -> bool:
    """After MuJoCo's physics step ``[t, t + h]``: the IMU's body-rate integral
    (:func:`accumulate_body_rate`) and, with the rotor model on, one RK4 step of the motor
    states ``st.x[15:19]``; False when MuJoCo's state is no longer finite."""
    accumulate_body_rate(st, b.w_before, b.qvel[3:6], h)
    if rot.enabled != 0:
        _motor_rk4(st.x[15:19], st.omega_cmd, rot, t, h, b.k_motor)
    for i in range(b.qpos.shape[0]):
        if not np.isfinite(b.qpos[i]):
            return False
    return True


def _contact_summary(model, data, tool_geom: int, ceiling_geom: int  # type: ignore[no-untyped-def]
                     ) -> tuple[int, float, float]:
    """Number of penetrating tool-ceiling contacts, their total normal force (N) and deepest
    penetration (m; -inf when none). A contact counts while the geometries overlap
    (``dist < 0``), as in the built-in model; MuJoCo's soft-constraint force can be zero at
    an instant of overlap."""
    import mujoco

    n, fn, depth = 0, 0.0, -math.inf
    f6 = np.empty(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if {int(c.geom1), int(c.geom2)} != {tool_geom, ceiling_geom} or c.dist >= 0.0:
            continue
        mujoco.mj_contactForce(model, data, i, f6)
        n += 1
        fn += max(float(f6[0]), 0.0)
        depth = max(depth, -float(c.dist))
    return n, fn, depth
