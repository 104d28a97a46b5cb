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
from aphi.sensing.ft_frames import sensor_to_body_aligned, sensor_to_com, sensor_to_tip
from aphi.sensing.ft_sensor import ft_sensor_imperfections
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
from aphi.sim.measure import ft_process_sample, measure_state
from aphi.sim.mujoco_model import (
    TIP_RADIUS_M,
    MujocoContact,
    _set_contact,
    build_mjcf,
    depth_damping_solref,
    mujoco_contact_parameters,
    place_ceiling,
)
from aphi.sim.mujoco_physics import (
    PHYSICS_WORK_ROWS,
    Applied,
    MujocoBuffers,
    MujocoPeriod,
    ToolArms,
    load_mujoco_library,
    mj_forward,
    mujoco_physics_period,
    mujoco_state,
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


def _entry(kernel: Any, *args: Any) -> Any:
    """``kernel``'s compiled entry point for the types of ``args`` (loaded from the cache or
    compiled now). Called directly, it skips the dispatcher's typing of every argument on
    every call, which for a record (a named tuple of arrays) costs 4-8 times the call itself
    (about 30 us for ``SimParams``, 14 us for ``SimState`` against 7 and 4 us): a MuJoCo run
    makes one such call per control step (:func:`mujoco_control_period`: the control step
    and the period's physics steps, MuJoCo's ``mj_step`` called from the compiled code; one
    call per stage made a ceiling run about a tenth slower). Only call it with
    arguments of those types (here: the same records, and numbers of the same kind)."""
    return kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))


class MujocoReading(NamedTuple):
    """What MuJoCo gives a control step (:func:`mujoco_control_step`), and its scratch."""

    sensordata: np.ndarray  # data.sensordata: the F/T site's [force, torque], robot on tool
    contact: np.ndarray     # (3,) [in contact (0/1), total f_n (N), deepest penetration (m)]
    work: np.ndarray        # (4, 6) scratch


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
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


NONFINITE = -1
""":func:`mujoco_control_period`'s code for a MuJoCo state that is no longer finite."""


@njit(cache=True, _nrt=False)
def mujoco_control_period(V: SimParams, st: SimState, k: int, sc: LoopScratch,
                          reading: MujocoReading, row: np.ndarray, run: MujocoPeriod) -> int:
    """Control period ``k`` of a MuJoCo run in one compiled call: the plant state from
    MuJoCo's (:func:`~aphi.sim.mujoco_physics.mujoco_state`), the control step
    (:func:`mujoco_control_step`, its log row ``row``), the period's physics steps
    (:func:`~aphi.sim.mujoco_physics.mujoco_physics_period`) and, unless ``k`` is the run's
    last step, MuJoCo's ``mj_forward`` at the new state (its positions, contacts and F/T
    reading, which the next period reads). Returns the control step's status code, or
    :data:`NONFINITE`; 0: go on."""
    buf = run.buf
    mujoco_state(buf.qpos, buf.qvel, buf.xmat, st.x)
    code = mujoco_control_step(V, st, k, sc, reading, row)
    if code != 0:
        return code
    if not mujoco_physics_period(run, st, k):
        return NONFINITE
    if k + 1 < run.n:
        mj_forward(run.model, run.data)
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
        data.qpos, data.qvel, data.xmat[quad],
        Applied(data.xfrc_applied[quad], data.xfrc_applied[tool_body]),
        data.mocap_pos[mocap] if mocap >= 0 else np.zeros(3),
        data.mocap_quat[mocap] if mocap >= 0 else np.zeros(4),
        model.pair_solref[0] if model.npair > 0 else no_pair, mocap >= 0,
        float(V.contact.t_off), depth_damping, damping_per_m, profile, np.empty(4), np.empty(3),
        np.empty(3), np.empty((PHYSICS_WORK_ROWS, 6)), np.empty((5, 4)))
    run = MujocoPeriod(model._address, data._address, rot, V.sched, arms, buf, n_sub, h, dt_c,
                       n)
    # the kernel's entry point for these records' types (every call below passes the same)
    contact = np.zeros(3)
    reading = MujocoReading(data.sensordata, contact, np.empty((4, 6)))
    load_mujoco_library()
    period = _entry(mujoco_control_period, V, st, 0, sc, reading, log[0], run)
    status = "ok"
    rows = 0
    for k in range(n):
        # the contacts at the current state (mj_forward: before the run, then at the end of
        # each period)
        n_contact, fn, depth = _contact_summary(model, data, tool_geom, ceiling_geom)
        contact[0], contact[1], contact[2] = float(n_contact > 0), fn, depth
        code = period(V, st, k, sc, reading, log[k], run)
        if code > 0:
            status = STATUS_TEXT[code]
            break
        rows = k + 1
        if code == NONFINITE:
            status = "MuJoCo state became non-finite"
            break
    out = SimLog(log if rows == n else log[:rows].copy(), status=status)
    for i, w in enumerate(data.warning):
        if w.number > 0:
            out.warnings.append(f"MuJoCo warning {mujoco.mjtWarning(i).name}: {w.number} "
                                f"times (last info {w.lastinfo})")
    return out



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
