"""Compiled-loop containers: parameters and state of a batch of vehicles.

Every field has a leading vehicle dimension ``n``; a single run is ``n = 1``. The loop reads
vehicle ``i`` as ``P.field[i]``. These are plain namedtuples of float64/int64 arrays so numba
compiles (and caches) the loop for them; they are built from validated configs by
:mod:`aphi.sim.simulator`, never by hand.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["NXS", "STATUS_ESTIMATOR", "STATUS_NONFINITE", "STATUS_OK", "STATUS_SINGULAR",
           "WRENCH_SOURCES", "SimParams", "SimState"]

NXS = 20
"""Integrated state: plant (12), energy supplied, dissipated, |supplied| (J), rotor speeds (4,
rad/s; constant when the actuator model is off), energy through the actuator port (J: what the
rotors' deviation from the IDA-PBC input adds to ``H_d``; 0 without the actuator model)."""

STATUS_OK, STATUS_SINGULAR, STATUS_NONFINITE, STATUS_ESTIMATOR = 0, 1, 2, 3

WS_TRUE, WS_FT, WS_OBSERVER, WS_MOMENTUM = 0, 1, 2, 3
WRENCH_SOURCES = {"true": WS_TRUE, "ft_sensor": WS_FT, "observer": WS_OBSERVER,
                  "momentum_observer": WS_MOMENTUM}


class SimParams(NamedTuple):
    # vehicle (plant)
    m: np.ndarray          # (n,) kg
    g: np.ndarray          # (n,) m/s^2
    J: np.ndarray          # (n, 3, 3) kg m^2, body
    J_inv: np.ndarray      # (n, 3, 3)
    # controller's model of the vehicle (may differ from the plant's)
    c_m: np.ndarray        # (n,)
    c_J: np.ndarray        # (n, 3, 3)
    c_J_inv: np.ndarray    # (n, 3, 3)
    # IDA-PBC
    m_d: np.ndarray        # (n,)
    N: np.ndarray          # (n, 3, 3)
    N_inv: np.ndarray      # (n, 3, 3)
    K_p: np.ndarray        # (n, 3, 3)
    K_bar_R: np.ndarray    # (n, 3, 3)
    K_R: np.ndarray        # (n, 3, 3)
    k_d: np.ndarray        # (n,)
    k_T: np.ndarray        # (n,)
    k_bar_T: np.ndarray    # (n,)
    # tracker
    trk_K_p: np.ndarray    # (n, 3)
    trk_K_d: np.ndarray    # (n, 3)
    trk_K_i: np.ndarray    # (n, 3)
    trk_i_max: np.ndarray  # (n,) anti-windup bound (m/s^2)
    trk_s_max: np.ndarray  # (n,)
    trk_psi: np.ndarray    # (n,)
    # timing
    dt_control: np.ndarray  # (n,) s
    n_sub: np.ndarray       # (n,) int64 physics substeps per control period
    # scheduled inputs (padded per vehicle)
    reference: np.ndarray   # (n, R, 5) waypoints [t, x, y, z, press force N]
    n_reference: np.ndarray  # (n,) int64
    schedule: np.ndarray    # (n, S, SCHEDULE_WIDTH)
    wrench_table: np.ndarray  # (n, W, 7)
    # sensing: wrench source, noise (34)/(51)
    wrench_source: np.ndarray  # (n,) int64 WS_*
    noise_kind: np.ndarray     # (n,) int64 GAUSSIAN / UNIFORM
    noise_state: np.ndarray    # (n, 12) [position, attitude, velocity, euler rate]
    noise_wrench: np.ndarray   # (n, 6)
    noise_att_bias: np.ndarray  # (n, 3) constant attitude-estimate error
    # F/T sensor and pipeline
    ft_enabled: np.ndarray     # (n,) int64
    ft_div: np.ndarray         # (n,) int64 physics substeps per sensor sample
    ft_noise: np.ndarray       # (n, 6)
    ft_drift: np.ndarray       # (n, 6)
    ft_range: np.ndarray       # (n, 6)
    ft_tool_mass: np.ndarray   # (n,)
    ft_r_c: np.ndarray         # (n, 3) tool CoM from P_S, body-aligned
    R_SB: np.ndarray           # (n, 3, 3)
    d_s: np.ndarray            # (n, 3)
    d_l: np.ndarray            # (n, 3) body-aligned
    ft_sos: np.ndarray         # (n, S, 6)
    ft_zi: np.ndarray          # (n, S, 2)
    ftp: np.ndarray            # (n, 7) [dt, bias_tau, t_initial, f_thr, tau_thr, hold, use_flag]
    # observers (their own model of the vehicle)
    obs_enabled: np.ndarray    # (n,) int64
    obs_c: np.ndarray          # (n, 6)
    mom_enabled: np.ndarray    # (n,) int64
    mom_K: np.ndarray          # (n, 6)
    obs_m: np.ndarray          # (n,)
    obs_J: np.ndarray          # (n, 3, 3)
    # tool-tip contact with a ceiling profile
    contact_enabled: np.ndarray  # (n,) int64
    contact: np.ndarray        # (n, 4) [k, lambda, mu, v_eps]
    profile: np.ndarray        # (n, P, 2) [x, z_c]
    n_profile: np.ndarray      # (n,) int64
    r_tip: np.ndarray          # (n, 3) tool tip from the CoM, body frame
    log_every: np.ndarray      # (n,) int64 log one control step in this many
    # actuators (rotor allocation and motor dynamics)
    act_enabled: np.ndarray    # (n,) int64
    act_A: np.ndarray          # (n, 4, 4) [u_t, u_r] = A Omega^2
    act_A_inv: np.ndarray      # (n, 4, 4)
    act_w: np.ndarray          # (n, 4) [Omega_min^2, Omega_max^2, tau_up, tau_down] (plant)
    act_A_ctrl: np.ndarray     # (n, 4, 4) the controller's A (act_A_inv is its inverse)
    comp: np.ndarray           # (n,) int64 actuator compensation method (METHODS)
    comp_p: np.ndarray         # (n, 5) [tau_hat_up, tau_hat_down, k (1/s), wrench
    #                            derivative low-pass (s), rotor-speed source]
    telem: np.ndarray          # (n, 4) [enabled, control steps per sample, noise std (rad/s),
    #                            delay (control steps)]
    # state estimation: IMU, motion capture, UKF (state_source = "estimated")
    est_enabled: np.ndarray    # (n,) int64
    imu_noise: np.ndarray      # (n, 4) [acc std, gyro std, acc walk, gyro walk]
    mocap: np.ndarray          # (n, 4) [period s, position std m, attitude std rad, p_drop]
    mocap_latency: np.ndarray  # (n,) int64 latency in control steps
    mocap_windows: np.ndarray  # (n, W, 2) dropout windows [t0, t1) s
    n_mocap_windows: np.ndarray  # (n,) int64
    ukf_Q: np.ndarray          # (n, 15) process noise per step (filter's assumption)
    ukf_r: np.ndarray          # (n, 6) pose noise std (filter's assumption)
    ukf_w: np.ndarray          # (n, 4) unscented weights


class SimState(NamedTuple):
    x: np.ndarray          # (n, NXS) plant state + energy integrals
    u: np.ndarray          # (n, 4) held plant input [u_t, u_r body]
    comps: np.ndarray      # (n, 5, 4) held IDA-PBC components
    eta_star: np.ndarray   # (n, 3) held attitude set point
    u_o: np.ndarray        # (n, 4) held high-level input
    w_ref: np.ndarray      # (n,) work done on H_d by set-point changes (J)
    k: np.ndarray          # (n,) int64 next control step
    status: np.ndarray     # (n,) int64 STATUS_*
    trk_int: np.ndarray    # (n, 3) integral of the position error (m s)
    omega_cmd: np.ndarray  # (n, 4) held rotor speed commands (rad/s)
    sat: np.ndarray        # (n,) int64 last saturation flag of the allocation
    rng: np.ndarray        # (n, N_STREAMS) uint64 noise streams
    q_meas: np.ndarray     # (n, 6) state the controller saw at the last control step
    qd_meas: np.ndarray    # (n, 6)
    ft_bias: np.ndarray    # (n, 6) drifting sensor offset (sensor frame)
    ft_meas: np.ndarray    # (n, 6) last raw sample (sensor frame)
    ftp: np.ndarray        # (n, FTP_WIDTH) pipeline state
    ft_z: np.ndarray       # (n, S, 2, 6) low-pass state
    obs_wq: np.ndarray     # (n, 6) Lyapunov observer, generalized coordinates
    obs_w: np.ndarray      # (n, 6) Lyapunov observer estimate [f world, tau body]
    mom_w: np.ndarray      # (n, 6) momentum observer estimate
    imu_bias: np.ndarray   # (n, 6) true IMU biases [b_a, b_g] (body)
    imu: np.ndarray        # (n, 6) last IMU sample [a_m, w_m]
    imu_v_prev: np.ndarray  # (n, 3) world velocity at the previous control instant (m/s)
    imu_w_int: np.ndarray  # (n, 3) integral of the body rate over the current period (rad)
    mocap_next: np.ndarray  # (n,) time of the next capture (s)
    ukf_x: np.ndarray      # (n, B, 16) filter posterior ring buffer (slot k % B)
    ukf_P: np.ndarray      # (n, B, 15, 15) its covariance
    ukf_imu: np.ndarray    # (n, B, 6) IMU sample that propagated into each slot
    ukf_meas: np.ndarray   # (n, B, 8) pose captured at each slot [p, q, flag]
    est_nis: np.ndarray    # (n,) NIS of the pose fused at the last step (NaN: none)
    est_fused_t: np.ndarray  # (n,) capture time of the last fused pose (s)
    omega_des: np.ndarray  # (n, 4) rotor speeds that produce the IDA-PBC input (rad/s)
    omega_hat: np.ndarray  # (n, 4) the controller's motor model (rad/s)
    telem_buf: np.ndarray  # (n, L, 4) true rotor speeds of the last L control steps
    telem_meas: np.ndarray  # (n, 4) the latest telemetry reading (rad/s)
    w_prev: np.ndarray     # (n, 6) the controller's wrench at the previous control step
    w_rate: np.ndarray     # (n, 6) its (low-passed) slope
    rotor_fb: np.ndarray   # (n, 4) the rotor speeds the compensation used last (rad/s)
