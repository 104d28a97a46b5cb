"""MuJoCo as the physics engine of the contact experiments (cross-check of the built-in model).

The quadrotor is a free body (mass ``m``, inertia ``M_qr``) driven through ``xfrc_applied`` by
the built-in loop's own compiled control step (state measurement or UKF, observers, tracker,
IDA-PBC, rotor allocation; :func:`simulate_mujoco`);
the tool is a thin capsule on a massless child body (1e-6 kg) whose origin is the sensor
origin ``P_S``, with a MuJoCo force/torque sensor at a site in the sensor frame ``F_S``; the
ceiling is a heightfield turned upside down. Only the tool collides.

Frames: MuJoCo's world is z-up, ``W_mj = diag(1, -1, -1) W_ned`` (a rotation by pi about x);
the body frame is the same forward-right-down frame in both. MuJoCo's force sensor reports
the force the parent exerts on the child (the robot on the tool); aphi's convention is the
tool on the robot, hence a sign flip. The sensor imperfections (noise, drifting offset,
saturation) of :mod:`aphi.sensing.ft_sensor` are applied to MuJoCo's ideal reading.

Differences from the built-in model, by design of the engines: MuJoCo's contact is a soft
constraint (``solref`` time constant and damping ratio in place of a stiffness and a
Hunt-Crossley damping), its friction is a pyramidal/elliptic cone with true stiction rather
than a regularized Coulomb law, and the capsule tip has a 3 mm radius (contact a few
millimetres earlier than the built-in point tip).
"""

from __future__ import annotations

import math

import numpy as np

from aphi.config.models import AphiConfig
from aphi.model.frames import rotation_zyx
from aphi.model.rotors import motor_derivative, rotor_wrench
from aphi.sensing.ft_frames import sensor_to_body_aligned, sensor_to_com, sensor_to_tip
from aphi.sensing.ft_pipeline import ft_pipeline_step
from aphi.sensing.ft_sensor import ft_sensor_imperfections
from aphi.sim.log import SimLog
from aphi.sim.loop import (
    LOG_WIDTH,
    accumulate_body_rate,
    control_input,
    log_control_row,
    log_slices,
    measure_state,
    new_scratch,
)
from aphi.sim.params import state_at, vehicle_at
from aphi.sim.simulator import (
    STATUS_TEXT,
    Scenario,
    SimulationError,
    build_params,
    build_state,
    check_run_size,
    initial_state,
)

__all__ = ["build_mjcf", "check_mujoco_config", "simulate_mujoco"]

C = np.diag([1.0, -1.0, -1.0])
TIP_RADIUS_M = 0.003


def _quat(Rm: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(Rm).ravel())
    return q


def build_mjcf(cfg: AphiConfig, scenario: Scenario) -> tuple[str, np.ndarray]:
    """MJCF text of the vehicle, tool, F/T site and ceiling; and the heightfield data."""
    if scenario.ceiling is None:
        raise ValueError("the MuJoCo backend needs a scenario with a ceiling")
    v, tool, ct = cfg.vehicle, cfg.vehicle.tool, cfg.contact
    prof = scenario.ceiling
    x = np.linspace(prof[0, 0], prof[-1, 0], max(64, round((prof[-1, 0] - prof[0, 0])
                                                            / 0.002) + 1))
    zc = np.interp(x, prof[:, 0], prof[:, 1])
    lo, hi = float(zc.min()), float(zc.max())
    height = max(hi - lo, 1e-4)
    elev = (zc - lo) / height
    nrow = 3
    data = np.tile(elev, (nrow, 1))
    J = np.asarray(v.M_qr)
    x0 = initial_state(cfg, scenario)
    R0 = np.empty((3, 3))
    rotation_zyx(x0[6:9], R0)
    pos0 = C @ x0[:3]
    q0 = _quat(C @ R0)
    q_s = _quat(np.asarray(tool.R_sensor_to_body))
    d_s = np.asarray(tool.d_s_body_m)
    d_l = tool.d_l_body_m
    # solref time constant ~ 1 / (natural frequency of the vehicle mass on the contact spring)
    dt = 1.0 / cfg.rates.physics_hz
    tc = max(math.sqrt(v.m / ct.stiffness_N_per_m), 2.0 * dt)
    xml = f"""
<mujoco model="aphi-ceiling">
  <option timestep="{dt}" gravity="0 0 {-v.g}" integrator="RK4" cone="elliptic"/>
  <asset>
    <hfield name="ceiling" nrow="{nrow}" ncol="{len(x)}"
            size="{(x[-1] - x[0]) / 2} 2.0 {height} 0.05"/>
  </asset>
  <worldbody>
    <geom name="ceiling" type="hfield" hfield="ceiling" pos="{(x[0] + x[-1]) / 2} 0 {-lo}"
          euler="180 0 0" friction="{ct.friction_mu} 0.005 0.0001" solref="{tc} 1"
          contype="1" conaffinity="1"/>
    <body name="quad" pos="{pos0[0]} {pos0[1]} {pos0[2]}"
          quat="{q0[0]} {q0[1]} {q0[2]} {q0[3]}">
      <freejoint/>
      <inertial pos="0 0 0" mass="{v.m}"
                fullinertia="{J[0, 0]} {J[1, 1]} {J[2, 2]} {J[0, 1]} {J[0, 2]} {J[1, 2]}"/>
      <body name="tool" pos="{d_s[0]} {d_s[1]} {d_s[2]}">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <site name="ft" pos="0 0 0" quat="{q_s[0]} {q_s[1]} {q_s[2]} {q_s[3]}"/>
        <geom name="tool" type="capsule" fromto="0 0 0 {d_l[0]} {d_l[1]} {d_l[2]}"
              size="{TIP_RADIUS_M}" mass="0" friction="{ct.friction_mu} 0.005 0.0001"
              contype="1" conaffinity="1" condim="3"/>
      </body>
    </body>
  </worldbody>
  <sensor><force name="ft_force" site="ft"/><torque name="ft_torque" site="ft"/></sensor>
</mujoco>"""
    return xml, data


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

    xml, hdata = build_mjcf(cfg, scenario)
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = hdata.ravel()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    quad = model.body("quad").id
    tool_geom = model.geom("tool").id
    ceiling_geom = model.geom("ceiling").id

    P = build_params([cfg], [scenario])
    S = build_state([cfg], [scenario], P)
    V, st = vehicle_at(P, 0), state_at(S, 0)
    sc = new_scratch()
    x = st.x
    f, ft, rot = V.ftp, V.ft, V.rotors
    dt_c = 1.0 / cfg.rates.control_hz
    n_sub = cfg.rates.substeps
    h = dt_c / n_sub
    n = round(scenario.duration_s * cfg.rates.control_hz) + 1
    log = np.full((n, LOG_WIDTH), np.nan)
    sl = log_slices()
    ws, w_true, tip, u_now = np.empty(6), np.empty(6), np.empty(6), np.empty(4)
    w_before = np.empty(3)
    kr = np.empty((5, 4))
    status = "ok"
    rows = 0
    for k in range(n):
        t = k * dt_c
        Rmj = data.xmat[quad].reshape(3, 3)
        R = C @ Rmj
        x[0:3] = C @ data.qpos[:3]
        x[3:6] = C @ data.qvel[:3]
        x[6:9] = [math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                  math.atan2(R[1, 0], R[0, 0])]
        x[9:12] = data.qvel[3:6]
        code = measure_state(V, st, k, t, x, sc)
        if code != 0:
            status = STATUS_TEXT[code]
            break
        # F/T: MuJoCo's reading is the robot on the tool; aphi reports the tool on the robot
        w_ideal = -data.sensordata[:6]
        sensor_to_body_aligned(ft.R_SB, w_ideal, ws)
        sensor_to_com(sc.R, ft.d_s, ws, w_true)
        n_contact, fn, depth = _contact_summary(model, data, tool_geom, ceiling_geom)
        if ft.enabled != 0:
            raw = st.ft_meas
            raw[:] = w_ideal
            sat = ft_sensor_imperfections(ft.noise, ft.drift, ft.range, dt_c, st.ft_bias,
                                          st.rng, raw)
            ft_pipeline_step(raw, sat, n_contact > 0, sc.R_meas, ft.R_SB, ft.d_s, ft.d_l,
                             f.sos, f.zi, st.ft_z, st.ftp, ft.dt, f.bias_tau, f.t_initial,
                             f.f_thr, f.tau_thr, f.hold, f.use_flag != 0)
        sc.w_ctrl[:] = w_true                        # the true wrench, for that source
        code = control_input(V, st, k, t, sc)
        if code != 0:
            status = STATUS_TEXT[code]
            break
        row = log[k]
        log_control_row(V, st, k, t, x, sc, row)
        sensor_to_tip(sc.R, ft.d_l, ws, tip)
        row[sl["w_ext"]] = w_true
        row[sl["w_tip"]] = tip
        row[sl["f_contact"]] = tip[:3]
        row[sl["f_normal"]] = fn
        row[sl["penetration"]] = depth
        rows = k + 1
        # apply the input (world-frame force and torque at the CoM) and step the physics
        for _ in range(n_sub):
            if rot.enabled != 0:
                rotor_wrench(rot.A, x[15:19], u_now)
            else:
                u_now[:] = st.u
            data.xfrc_applied[quad, :3] = C @ (-u_now[0] * R[:, 2])
            data.xfrc_applied[quad, 3:] = C @ (R @ u_now[1:4])
            w_before[:] = data.qvel[3:6]
            mujoco.mj_step(model, data)
            accumulate_body_rate(st, w_before, data.qvel[3:6], h)
            if rot.enabled != 0:
                _motor_rk4(x[15:19], st.omega_cmd, float(rot.tau_up), float(rot.tau_down), h,
                           kr)
        if not np.all(np.isfinite(data.qpos)):
            status = "MuJoCo state became non-finite"
            break
    out = SimLog(log[:rows].copy(), status=status)
    for i, w in enumerate(data.warning):
        if w.number > 0:
            out.warnings.append(f"MuJoCo warning {mujoco.mjtWarning(i).name}: {w.number} "
                                f"times (last info {w.lastinfo})")
    return out


def _motor_rk4(omega: np.ndarray, cmd: np.ndarray, tau_up: float, tau_down: float, h: float,
               k: np.ndarray) -> None:
    """One RK4 step of the motor model :func:`motor_derivative` (``k``: (5, 4) scratch)."""
    motor_derivative(omega, cmd, tau_up, tau_down, k[0])
    k[4] = omega + 0.5 * h * k[0]
    motor_derivative(k[4], cmd, tau_up, tau_down, k[1])
    k[4] = omega + 0.5 * h * k[1]
    motor_derivative(k[4], cmd, tau_up, tau_down, k[2])
    k[4] = omega + h * k[2]
    motor_derivative(k[4], cmd, tau_up, tau_down, k[3])
    omega += h / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])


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
