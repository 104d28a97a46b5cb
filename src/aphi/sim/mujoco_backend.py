"""MuJoCo as the physics engine of the contact experiments (cross-check of the built-in model).

The quadrotor is a free body (mass ``m``, inertia ``M_qr``) driven through ``xfrc_applied`` by
the same compiled controller, tracker, noise, F/T pipeline and kernels as the built-in loop;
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
from aphi.control.idapbc import CONTROLLER_TMP_ROWS, idapbc_plant_input
from aphi.control.tracker import position_tracker, tracker_integral
from aphi.model.frames import euler_rate_matrix, rotation_zyx
from aphi.model.port_hamiltonian import desired_hamiltonian
from aphi.sensing.ft_frames import sensor_to_body_aligned, sensor_to_com, sensor_to_tip
from aphi.sensing.ft_pipeline import (
    FTP_BAD,
    FTP_COM,
    FTP_CONTACT,
    FTP_FILT,
    FTP_LAST_CONTACT,
    FTP_RAW,
    FTP_TIP,
    FTP_UNB,
    FTP_WIDTH,
    butterworth_sos,
    ft_pipeline_step,
)
from aphi.sensing.ft_sensor import ft_sensor_imperfections
from aphi.sensing.noise import GAUSSIAN, STREAM_STATE, UNIFORM, add_noise, seed_streams
from aphi.sim.log import SimLog
from aphi.sim.loop import LOG_WIDTH, log_slices
from aphi.sim.reference import reference_at
from aphi.sim.simulator import Scenario, SimulationError, initial_state

__all__ = ["build_mjcf", "simulate_mujoco"]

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


def simulate_mujoco(cfg: AphiConfig, scenario: Scenario) -> SimLog:
    """Run one vehicle with MuJoCo physics; returns a :class:`SimLog` like the built-in loop
    (energy columns are NaN: MuJoCo's contact dissipation is not booked)."""
    import mujoco

    xml, hdata = build_mjcf(cfg, scenario)
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = hdata.ravel()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    quad = model.body("quad").id
    tool_geom = model.geom("tool").id
    ceiling_geom = model.geom("ceiling").id

    v, g, ida, trk, sen = cfg.vehicle, cfg.vehicle.g, cfg.idapbc, cfg.tracker, cfg.sensing
    m = float(v.m)
    J = np.ascontiguousarray(v.M_qr, dtype=float)
    J_inv = np.linalg.inv(J)
    N = np.ascontiguousarray(ida.N, dtype=float)
    N_inv = np.linalg.inv(N)
    K_p = np.ascontiguousarray(ida.K_p, dtype=float)
    K_R = np.ascontiguousarray(ida.K_R, dtype=float)
    k_T = ida.k_T(m)
    R_SB = np.ascontiguousarray(v.tool.R_sensor_to_body, dtype=float)
    d_s = np.asarray(v.tool.d_s_body_m, dtype=float)
    d_l = v.tool.d_l_body_m
    fts, ftpc = sen.ft_sensor, sen.ft_pipeline
    sos, zi = butterworth_sos(ftpc.lowpass_order, ftpc.lowpass_cutoff_hz, cfg.rates.control_hz)
    z = np.zeros((sos.shape[0], 2, 6))
    st = np.zeros(FTP_WIDTH)
    st[FTP_LAST_CONTACT] = -np.inf
    bias = np.array(fts.offset, dtype=float)
    rng = seed_streams(cfg.seed)
    kind = GAUSSIAN if sen.noise.kind == "gaussian" else UNIFORM
    lv_q = np.r_[sen.noise.position_m, sen.noise.attitude_rad]
    lv_qd = np.r_[sen.noise.velocity_mps, sen.noise.euler_rate_radps]
    source = sen.wrench_source
    if source not in ("true", "ft_sensor"):
        raise ValueError("the MuJoCo backend supports wrench_source 'true' or 'ft_sensor'")
    if sen.state_source != "true" or cfg.vehicle.rotors.enabled:
        raise ValueError("the MuJoCo backend supports sensing.state_source 'true' without the "
                         "rotor model (vehicle.rotors.enabled = false) only")

    dt_c = 1.0 / cfg.rates.control_hz
    n_sub = cfg.rates.substeps
    n = round(scenario.duration_s * cfg.rates.control_hz) + 1
    log = np.full((n, LOG_WIDTH), np.nan)
    sl = log_slices()
    R = np.empty((3, 3))
    R_meas = np.empty((3, 3))
    T = np.empty((3, 3))
    p_d, v_d, a_ff = np.empty(3), np.empty(3), np.zeros(3)
    integ = np.zeros(3)
    K_i = np.ascontiguousarray(trk.K_i_pos, dtype=float)
    eta_star, u_o = np.empty(3), np.empty(4)
    comps, u = np.zeros((5, 4)), np.zeros(4)
    ctmp = np.empty((CONTROLLER_TMP_ROWS, 6))
    ws, w_true, w_ideal = np.empty(6), np.empty(6), np.empty(6)
    status = "ok"
    rows = 0
    for k in range(n):
        t = k * dt_c
        Rmj = data.xmat[quad].reshape(3, 3)
        R[:] = C @ Rmj
        eta = np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))),
                        math.atan2(R[1, 0], R[0, 0])])
        omega = data.qvel[3:6].copy()
        euler_rate_matrix(eta, T)
        q = np.r_[C @ data.qpos[:3], eta]
        q_dot = np.r_[C @ data.qvel[:3], T @ omega]
        qm, qdm = q.copy(), q_dot.copy()
        add_noise(rng, STREAM_STATE, kind, lv_q, qm)
        add_noise(rng, STREAM_STATE, kind, lv_qd, qdm)
        qm[3:6] += sen.noise.attitude_bias_rad
        rotation_zyx(qm[3:6], R_meas)
        # F/T: MuJoCo's reading is the robot on the tool; aphi reports the tool on the robot
        w_ideal[:] = -data.sensordata[:6]
        sensor_to_body_aligned(R_SB, w_ideal, ws)
        sensor_to_com(R, d_s, ws, w_true)
        raw = w_ideal.copy()
        sat = ft_sensor_imperfections(np.asarray(fts.noise_std), np.asarray(
            fts.drift_std_per_sqrt_s), np.asarray(fts.range), dt_c, bias, rng, raw)
        n_contact, fn, depth = _contact_summary(model, data, tool_geom, ceiling_geom)
        ft_pipeline_step(raw, sat, n_contact > 0, R_meas, R_SB, d_s, d_l, sos, zi, z, st, dt_c,
                         ftpc.bias_time_constant_s, ftpc.bias_initial_window_s,
                         ftpc.contact_force_N, ftpc.contact_torque_Nm, ftpc.contact_hold_s,
                         ftpc.contact_detection == "flag")
        f_press = reference_at(t, scenario.reference, p_d, v_d)
        tracker_integral(p_d, qm[:3], K_i, trk.integral_limit_mps2, dt_c, integ, a_ff)
        ok = position_tracker(qm[:3], qdm[:3], qm[3:6], p_d, v_d, a_ff, m, g,
                              np.asarray(trk.K_p_pos), np.asarray(trk.K_d_pos),
                              math.sin(trk.tilt_limit_rad), trk.psi_star_rad, f_press,
                              eta_star, u_o)
        w_ctrl = st[FTP_COM:FTP_COM + 6].copy() if source == "ft_sensor" else w_true.copy()
        ok = ok and idapbc_plant_input(qm, qdm, w_ctrl, eta_star, u_o, m, g, J, J_inv, ida.m_d,
                                       N, N_inv, K_p, ida.k_d, k_T, K_R, comps, u, ctmp)
        if not ok:
            status = "attitude reached the Euler singularity or a non-finite input"
            break
        row = log[k]
        row[sl["t"]] = t
        row[sl["p"]], row[sl["v"]], row[sl["eta"]] = q[:3], q_dot[:3], q[3:]
        row[sl["eta_dot"]], row[sl["omega"]] = q_dot[3:], omega
        row[sl["u"]] = u
        for name, j in (("u_es", 0), ("u_di", 1), ("u_w", 2), ("u_o", 3), ("u_i", 4)):
            row[sl[name]] = comps[j]
        row[sl["eta_star"]], row[sl["p_d"]], row[sl["v_d"]] = eta_star, p_d, v_d
        row[sl["w_ext"]], row[sl["w_ctrl"]] = w_true, w_ctrl
        row[sl["q_meas"]], row[sl["q_dot_meas"]] = qm, qdm
        tip = np.empty(6)
        sensor_to_tip(R, d_l, ws, tip)
        row[sl["w_tip"]] = tip
        for name, off in (("ft_raw", FTP_RAW), ("ft_filtered", FTP_FILT),
                          ("ft_unbiased", FTP_UNB), ("ft_com", FTP_COM), ("ft_tip", FTP_TIP)):
            row[sl[name]] = st[off:off + 6]
        row[sl["ft_contact"]], row[sl["ft_bad_samples"]] = st[FTP_CONTACT], st[FTP_BAD]
        row[sl["f_contact"]] = tip[:3]
        row[sl["f_normal"]] = fn
        row[sl["penetration"]] = depth
        row[sl["f_press"]] = f_press
        row[sl["H_d"]] = desired_hamiltonian(q, q_dot, eta_star, ida.m_d, N, K_p, g)
        rows = k + 1
        # apply the input (world-frame force and torque at the CoM) and step the physics
        f_w = -u[0] * R[:, 2]
        tau_w = R @ u[1:4]
        data.xfrc_applied[quad, :3] = C @ f_w
        data.xfrc_applied[quad, 3:] = C @ tau_w
        for _ in range(n_sub):
            mujoco.mj_step(model, data)
        if not np.all(np.isfinite(data.qpos)):
            status = "MuJoCo state became non-finite"
            break
    out = SimLog(log[:rows].copy(), status=status)
    if status != "ok":
        raise SimulationError(f"MuJoCo run stopped at t = {rows * dt_c:.3f} s: {status}", out)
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
