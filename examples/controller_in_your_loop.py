"""The IDA-PBC controller inside your own simulation loop (no aphi simulator).

A rigid body (Newton-Euler, explicit Euler at 1 kHz, your code) flown by aphi's position
tracker and IDA-PBC through their Python API, with a 2 N push at the tool tip for 0.3 s; the
controller is fed the true wrench. Prints the peak pitch and the final position error.

    python examples/controller_in_your_loop.py [--seconds 5]
"""

from __future__ import annotations

import argparse

import numpy as np

from aphi import IdaPbc, PositionTracker, load_config
from aphi._validation import number_in
from aphi.model.frames import euler_rate_matrix, rotation_zyx


def main(seconds: float) -> None:
    cfg = load_config("paper")
    ctrl = IdaPbc(cfg.vehicle, cfg.idapbc)
    tracker = PositionTracker(cfg.vehicle, cfg.tracker)
    m, g = cfg.vehicle.m, cfg.vehicle.g
    J = np.asarray(cfg.vehicle.M_qr)
    r_tip = np.asarray(cfg.vehicle.tool.tip_body_m)
    dt = 1e-3
    p = np.array([0.0, 0.0, -1.0])          # NED position (m)
    v = np.zeros(3)                          # world velocity (m/s)
    eta = np.zeros(3)                        # ZYX Euler angles (rad)
    omega = np.zeros(3)                      # body angular velocity (rad/s)
    R, T = np.empty((3, 3)), np.empty((3, 3))
    peak = 0.0
    for k in range(round(seconds / dt)):
        t = k * dt
        rotation_zyx(eta, R)
        euler_rate_matrix(eta, T)
        # the push: 2 N upward (NED -z) at the tool tip between 1.0 and 1.3 s
        f_ext = np.array([0.0, 0.0, -2.0]) if 1.0 <= t < 1.3 else np.zeros(3)
        tau_ext = np.cross(r_tip, R.T @ f_ext)                  # body torque about the CoM
        w_ext = np.r_[f_ext, tau_ext]                           # [f world, tau body]
        q, q_dot = np.r_[p, eta], np.r_[v, T @ omega]
        eta_star, u_o = tracker.command(q, q_dot, p_d=np.array([0.0, 0.0, -1.0]))
        u = ctrl.input(q, q_dot, w_ext, eta_star, u_o)          # [thrust, body torque]
        # your plant: Newton-Euler, thrust along -z_B
        a = np.array([0.0, 0.0, g]) + (f_ext - u[0] * R[:, 2]) / m
        omega_dot = np.linalg.solve(J, u[1:] + tau_ext - np.cross(omega, J @ omega))
        p, v = p + dt * v, v + dt * a
        eta, omega = eta + dt * (T @ omega), omega + dt * omega_dot
        peak = max(peak, abs(eta[1]))
    print(f"peak pitch {peak:.4f} rad; final position error "
          f"{np.linalg.norm(p - [0.0, 0.0, -1.0]):.4f} m")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    # the push ends at 1.3 s: a shorter run would show nothing of it
    ap.add_argument("--seconds", type=number_in(2.0, 600.0, "--seconds"), default=5.0)
    main(ap.parse_args().seconds)
