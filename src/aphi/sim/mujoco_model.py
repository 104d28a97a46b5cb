"""The MuJoCo model of the vehicle, its tool and the ceiling (MJCF), and the contact
parameters that make MuJoCo's contact the built-in law's (static stiffness, depth damping)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from aphi.config.models import AphiConfig, ContactConfig
from aphi.model.frames import rotation_zyx
from aphi.sim.contact import ceiling_contact_geometry
from aphi.sim.simulator import (
    Scenario,
    initial_state,
)

C = np.diag([1.0, -1.0, -1.0])


TIP_RADIUS_M = 0.003
"""Radius (m) of the sphere on the tool tip in MuJoCo (the plane is set back by it)."""


FAR_M = 1.0e3
"""Where the ceiling plane goes (m above the tip) while the tip is off the profile."""


class MujocoContact(NamedTuple):
    """MuJoCo contact parameters equivalent to a built-in contact law (direct forms)."""

    solref: tuple[float, float]             # (-k, -b): k (1/s^2 per A_hat), b (1/s per A_hat)
    solreffriction: tuple[float, float]     # (0, -b_f): viscous stiction below the cone
    solimp: float                           # constant impedance d
    inertance_kg: float                     # 1 / R, the mass the soft contact adds


def mujoco_contact_parameters(contact: ContactConfig, inv_weight: float) -> MujocoContact:
    """MuJoCo's ``solref`` / ``solreffriction`` / ``solimp`` for the built-in contact law.

    ``inv_weight`` is ``A_hat`` (1/kg), MuJoCo's approximate inverse inertia of the contact
    (``body_invweight0`` of the tool body). With ``d`` the constant impedance:

    * stiffness ``k = k_c (1 - d) A_hat`` (the static stiffness is then ``k_c``);
    * damping ``b = lambda f_ref (1 - d) A_hat``: the Hunt-Crossley damping ``k_c lambda
      delta`` at the depth ``delta = f_ref / k_c`` of the reference normal force;
    * friction ``b_f = (mu f_ref / v_s) (1 - d) A_hat``: a viscous law of slope
      ``mu f_ref / v_s`` below the cone, ``v_s`` = ``mujoco_stiction_velocity_mps``.
    """
    d = float(contact.mujoco_impedance)
    scale = (1.0 - d) * inv_weight
    f_ref = float(contact.reference_normal_force_N)
    k = float(contact.stiffness_N_per_m) * scale
    b = float(contact.hunt_crossley_s_per_m) * f_ref * scale
    b_f = float(contact.friction_mu) * f_ref / float(contact.mujoco_stiction_velocity_mps) \
        * scale
    return MujocoContact((-k, -b), (0.0, -b_f), d, d / scale)


def depth_damping_solref(contact: ContactConfig, mc: MujocoContact, depth_m: float) -> float:
    """The damping entry of ``solref`` (direct form, ``-b``) that gives MuJoCo's contact the
    built-in Hunt-Crossley damping ``k_c lambda delta`` at the tip's depth ``delta``
    (``contact.mujoco_damping = "depth"``; written before every physics step): the mapped
    reference damping with ``f_ref`` replaced by ``k_c delta``, zero at touch-down.

    Parameters
    ----------
    contact : ContactConfig
        The built-in contact law.
    mc : MujocoContact
        Its mapping (:func:`mujoco_contact_parameters`), whose stiffness ``k`` carries the
        scale ``(1 - d) A_hat``.
    depth_m : float
        The tip's penetration (m); a negative value (no contact) counts as zero.
    """
    return -float(contact.hunt_crossley_s_per_m) * -mc.solref[0] * max(depth_m, 0.0)


def _quat(Rm: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(Rm).ravel())
    return q


def build_mjcf(cfg: AphiConfig, scenario: Scenario) -> str:
    """MJCF text of the vehicle, tool, F/T site and (with a ceiling) the ceiling plane; the
    contact parameters are placeholders until :func:`_set_contact` (they need the compiled
    model's ``body_invweight0``)."""
    v, tool, ct = cfg.vehicle, cfg.vehicle.tool, cfg.contact
    J = np.asarray(v.M_qr)
    x0 = initial_state(cfg, scenario)
    R0 = np.empty((3, 3))
    rotation_zyx(x0[6:9], R0)
    pos0 = C @ x0[:3]
    q0 = _quat(C @ R0)
    q_s = _quat(np.asarray(tool.R_sensor_to_body))
    d_s = np.asarray(tool.d_s_body_m)
    d_l = tool.d_l_body_m
    dt = 1.0 / cfg.rates.physics_hz
    ceiling = pair = ""
    if scenario.ceiling is not None:
        ceiling = f"""
    <body name="ceiling" mocap="true" pos="0 0 {FAR_M}" quat="0 1 0 0">
      <geom name="ceiling" type="plane" size="0 0 1" contype="0" conaffinity="0"/>
    </body>"""
        mu = ct.friction_mu
        pair = f"""
  <contact>
    <pair name="tip_ceiling" geom1="tip" geom2="ceiling" condim="3"
          friction="{mu} {mu} 0 0 0" solref="-1 -1" solreffriction="0 -1"
          solimp="{ct.mujoco_impedance} {ct.mujoco_impedance} 0.001 0.5 2"/>
  </contact>"""
    return f"""
<mujoco model="aphi">
  <option timestep="{dt}" gravity="0 0 {-v.g}" integrator="RK4" cone="elliptic"/>
  <worldbody>{ceiling}
    <body name="quad" pos="{pos0[0]} {pos0[1]} {pos0[2]}"
          quat="{q0[0]} {q0[1]} {q0[2]} {q0[3]}">
      <freejoint/>
      <inertial pos="0 0 0" mass="{v.m}"
                fullinertia="{J[0, 0]} {J[1, 1]} {J[2, 2]} {J[0, 1]} {J[0, 2]} {J[1, 2]}"/>
      <body name="tool" pos="{d_s[0]} {d_s[1]} {d_s[2]}">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
        <site name="ft" pos="0 0 0" quat="{q_s[0]} {q_s[1]} {q_s[2]} {q_s[3]}"/>
        <geom name="tool" type="capsule" fromto="0 0 0 {d_l[0]} {d_l[1]} {d_l[2]}"
              size="{TIP_RADIUS_M}" mass="0" contype="0" conaffinity="0"/>
        <geom name="tip" type="sphere" pos="{d_l[0]} {d_l[1]} {d_l[2]}"
              size="{TIP_RADIUS_M}" mass="0" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>{pair}
  <sensor><force name="ft_force" site="ft"/><torque name="ft_torque" site="ft"/></sensor>
</mujoco>"""


def _set_contact(model, cfg: AphiConfig) -> MujocoContact | None:  # type: ignore[no-untyped-def]
    """Write the mapped contact parameters into the compiled model's tip-ceiling pair."""
    if model.npair == 0:
        return None
    mc = mujoco_contact_parameters(cfg.contact, float(model.body_invweight0[model.body(
        "tool").id, 0]))
    model.pair_solref[0] = mc.solref
    model.pair_solreffriction[0] = mc.solreffriction
    return mc


@njit(cache=True, _nrt=False)
def place_ceiling(profile: np.ndarray, p_tip_ned: np.ndarray, radius: float,
                  pos_out: np.ndarray, quat_out: np.ndarray) -> bool:
    """Pose (MuJoCo world) of the ceiling plane for the tip at ``p_tip_ned``: the face of the
    ceiling solid the built-in model pushes the tip out through
    (:func:`aphi.sim.contact.ceiling_contact_geometry`: the profile's tangent at ``x_tip``, or
    an end face when it is nearer), set back by ``radius`` into the ceiling, normal into the
    free region; False (plane moved ``FAR_M`` above) when the tip is off the profile.

    The plane's frame is ``Rx(pi) Ry(phi)`` with ``phi = atan2(n_x, n_z)`` of the NED normal
    (``tan(phi) = -z_c'`` on the underside, ``+-pi/2`` on an end): its quaternion is
    ``(0, cos(phi/2), 0, sin(phi/2))``.
    """
    inside, delta, n0, n2 = ceiling_contact_geometry(profile, profile.shape[0],
                                                     p_tip_ned[0], p_tip_ned[2])
    if not inside:
        pos_out[0] = p_tip_ned[0]
        pos_out[1] = -p_tip_ned[1]
        pos_out[2] = -p_tip_ned[2] + FAR_M
        quat_out[0], quat_out[1], quat_out[2], quat_out[3] = 0.0, 1.0, 0.0, 0.0
        return False
    # the point of the face nearest the tip (the tip moved out by delta along the normal),
    # moved by `radius` against the normal
    pos_out[0] = p_tip_ned[0] + (delta - radius) * n0
    pos_out[1] = -p_tip_ned[1]
    pos_out[2] = -(p_tip_ned[2] + (delta - radius) * n2)
    half = 0.5 * math.atan2(n0, n2)
    quat_out[0], quat_out[1], quat_out[2], quat_out[3] = 0.0, math.cos(half), 0.0, math.sin(half)
    return True
