"""The physics side of a MuJoCo run (:mod:`aphi.sim.mujoco_backend`), compiled: the wrenches
MuJoCo applies over a physics step, the ceiling plane under the tool tip, the motor states
integrated alongside, and MuJoCo's own ``mj_step`` and ``mj_forward`` called from the
compiled code.

MuJoCo's C functions are called by name (``numba.types.ExternalFunction``) on the addresses
of the run's ``mjModel`` and ``mjData`` (the Python objects' ``_address``), once MuJoCo's
shared library is loaded into the process for the JIT's linker (:func:`load_mujoco_library`):
the calls are the ones the Python bindings make (the same functions on the same memory), so a
run gives the same numbers bit for bit, without a trip through Python for each of the
physics steps of a control period and the kernels' arguments for each of those calls.
MuJoCo's warnings go through the callback the run installs (the bindings' trampoline takes
the GIL, which the compiled code holds).
"""

from __future__ import annotations

import glob
import math
import os
from typing import NamedTuple

import numpy as np
from numba import njit, types

from aphi.model.frames import quat_rotation
from aphi.model.rotors import Rotors, faulted_motor_derivative, faulted_rotor_wrench
from aphi.sim.contact import ceiling_contact_geometry
from aphi.sim.disturbances import Schedule, scheduled_wrench
from aphi.sim.measure import accumulate_body_rate
from aphi.sim.mujoco_model import TIP_RADIUS_M, place_ceiling
from aphi.sim.params import SimState

__all__ = ["PHYSICS_WORK_ROWS", "Applied", "MujocoBuffers", "MujocoPeriod", "ToolArms",
           "after_mujoco_step", "before_mujoco_step", "load_mujoco_library",
           "mujoco_physics_period", "mujoco_state", "physics_step_inputs"]

mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))
"""MuJoCo's ``mj_step(const mjModel*, mjData*)`` (the addresses as integers)."""
mj_forward = types.ExternalFunction("mj_forward", types.void(types.intp, types.intp))
"""MuJoCo's ``mj_forward(const mjModel*, mjData*)``."""

_LOADED: list[str] = []


def load_mujoco_library() -> str:
    """Load MuJoCo's shared library (the one its Python package ships and its bindings use)
    for the JIT's linker, so that the kernels calling :data:`mj_step` and :data:`mj_forward`
    can be compiled or loaded from the cache; returns its path. Idempotent.

    Raises
    ------
    RuntimeError
        When the package's folder holds no ``libmujoco`` library.
    """
    if _LOADED:
        return _LOADED[0]
    import llvmlite.binding as ll
    import mujoco

    where = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(where, "libmujoco.so*"))
                   + glob.glob(os.path.join(where, "libmujoco*.dylib"))
                   + glob.glob(os.path.join(where, "mujoco.dll")))
    if not found:
        raise RuntimeError(f"MuJoCo's shared library is not in {where}: the MuJoCo backend "
                           "needs the mujoco package's own build")
    ll.load_library_permanently(found[0])
    _LOADED.append(found[0])
    return found[0]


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
    xmat: np.ndarray        # (9,) data.xmat of the quad: its rotation (MuJoCo world)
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


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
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


@njit(cache=True, _nrt=False)
def mujoco_state(qpos: np.ndarray, qvel: np.ndarray, xmat: np.ndarray, x: np.ndarray) -> None:
    """The loop's plant state ``x[0:12]`` (NED position and velocity, ZYX Euler angles, body
    rate) from MuJoCo's free body (``qpos``, ``qvel``; ``xmat``: its rotation, row-major, in
    MuJoCo's z-up world): ``p = C p_mj``, ``v = C v_mj`` and ``R = C R_mj`` with
    ``C = diag(1, -1, -1)``, the angles from ``R`` and the body rate as MuJoCo's (the same
    forward-right-down body frame in both)."""
    for i in range(3):
        sign = 1.0 if i == 0 else -1.0
        x[i] = sign * qpos[i]
        x[3 + i] = sign * qvel[i]
    r20, r21, r22 = -xmat[6], -xmat[7], -xmat[8]
    x[6] = math.atan2(r21, r22)
    x[7] = -math.asin(max(-1.0, min(1.0, r20)))
    x[8] = math.atan2(-xmat[3], xmat[0])
    for i in range(3):
        x[9 + i] = qvel[3 + i]



class MujocoPeriod(NamedTuple):
    """What one control period of a MuJoCo run steps: MuJoCo's model and data (their
    addresses), the views of their arrays and the run's constants."""

    model: int              # the mjModel's address (MjModel._address)
    data: int               # the mjData's address (MjData._address)
    rot: Rotors
    sched: Schedule
    arms: ToolArms
    buf: MujocoBuffers
    n_sub: int              # physics steps per control period
    h: float                # physics step (s)
    dt: float               # control period (s)
    n: int                  # control steps of the run


@njit(cache=True, _nrt=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def mujoco_physics_period(run: MujocoPeriod, st: SimState, k: int) -> bool:
    """The physics steps of control period ``k`` (from ``t = k dt``): for each, the applied
    wrenches and the ceiling (:func:`before_mujoco_step`), MuJoCo's ``mj_step`` and the
    motor and IMU states (:func:`after_mujoco_step`). Returns the last step's finiteness
    check (False: MuJoCo's state is no longer finite)."""
    rot, sched, arms, buf, h = run.rot, run.sched, run.arms, run.buf, run.h
    x = st.x
    t = k * run.dt
    finite = True
    for j in range(run.n_sub):
        t_phys = t + j * h
        before_mujoco_step(rot, sched, arms, st.u, x[15:19], t_phys, h, buf)
        mj_step(run.model, run.data)
        finite = after_mujoco_step(rot, st, t_phys, h, buf)
    return finite
