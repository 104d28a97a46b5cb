"""Tool-tip contact with a ceiling given by a height profile (paper Sec. 4.5).

The ceiling is the surface ``z = z_c(x)`` (NED: it lies above the robot, the free region is
``z > z_c``), the same for every ``y``, given by a table of points ``(x_k, z_k)`` with strictly
increasing ``x`` and linear interpolation in between (outside the table there is no ceiling).
Detection is exact for that profile: the tip at ``p`` touches when ``p_z < z_c(p_x)``.

The ceiling is a solid (the region ``z < z_c(x)`` over ``[x_0, x_1]``), so it has end faces:
a tip inside it is pushed out through the nearest face (:func:`ceiling_contact_geometry`), the
underside or an end. A tip that went round an end and comes back above the underside's level
meets the end face, not a step of ``z_c - p_z`` in penetration (an impulse from inside the
ceiling). While the underside is the nearest face, which it is wherever the penetration is
smaller than the distance to an end, nothing changes.

Contact law at the tool tip (world frame):

* on the underside, normal ``n = (-z_c', 0, 1) / sqrt(1 + z_c'^2)`` (into the free region),
  penetration ``delta = (z_c(p_x) - p_z) / sqrt(1 + z_c'^2)``; on an end face ``n = (-1, 0, 0)``
  at ``x_0`` or ``(1, 0, 0)`` at ``x_1`` and ``delta`` the distance to it; the rate
  ``delta_dot = -v . n``;
* normal force, Hunt-Crossley with exponent 1, never pulling:
  ``f_n = max(0, k delta (1 + lambda delta_dot))``: continuous at touch-down, its damping part
  ``k lambda delta delta_dot^2 >= 0`` only dissipates and the clamp only removes force while the
  tip separates, so the contact never creates energy;
* friction, Coulomb with a regularized stick/slip law:
  ``f_t = -mu f_n v_t / sqrt(|v_t|^2 + v_eps^2)`` (``v_t`` the tangential tip velocity): exact
  Coulomb for ``|v_t| >> v_eps``, a steep viscous law below it in place of true stiction.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

__all__ = ["Contact", "ceiling_contact_geometry", "ceiling_height", "contact_record",
           "tip_contact_force"]


@njit(cache=True, _nrt=False)
def ceiling_height(profile: np.ndarray, n: int, x: float) -> tuple[bool, float, float]:
    """``(inside, z_c(x), z_c'(x))`` of the piecewise-linear profile ``profile[:n]`` (x, z)."""
    if n < 2 or x < profile[0, 0] or x > profile[n - 1, 0]:
        return False, 0.0, 0.0
    lo, hi = 0, n - 1
    while hi - lo > 1:                      # bisection: profiles may be dense tables
        mid = (lo + hi) // 2
        if profile[mid, 0] <= x:
            lo = mid
        else:
            hi = mid
    dx = profile[hi, 0] - profile[lo, 0]
    slope = (profile[hi, 1] - profile[lo, 1]) / dx
    return True, profile[lo, 1] + slope * (x - profile[lo, 0]), slope


@njit(cache=True, _nrt=False)
def ceiling_contact_geometry(profile: np.ndarray, n: int, x: float, z: float
                             ) -> tuple[bool, float, float, float]:
    """``(on_profile, delta, n_x, n_z)`` for a tip at ``(x, z)`` (NED): the face of the ceiling
    solid the tip is pushed out through and its penetration ``delta`` along the normal
    ``(n_x, 0, n_z)`` into the free region (``delta <= 0``: no contact; then the underside's
    tangent). The face is the nearest of the underside and the two end faces."""
    inside, zc, s = ceiling_height(profile, n, x)
    if not inside:
        return False, -math.inf, 0.0, 1.0
    norm = math.sqrt(1.0 + s * s)
    delta = (zc - z) / norm
    n0, n2 = -s / norm, 1.0 / norm
    if delta > 0.0:
        d_lo, d_hi = x - profile[0, 0], profile[n - 1, 0] - x
        if d_lo < delta and d_lo <= d_hi:
            return True, d_lo, -1.0, 0.0
        if d_hi < delta:
            return True, d_hi, 1.0, 0.0
    return True, delta, n0, n2


class Contact(NamedTuple):
    """Tool-tip contact with a ceiling profile (one vehicle; a batch has a leading vehicle
    axis, profiles zero-padded)."""

    enabled: int    # int
    k: float        # N/m
    lam: float      # Hunt-Crossley lambda (s/m)
    mu: float       # friction coefficient
    v_eps: float    # stiction velocity (m/s)
    profile: np.ndarray  # (P, 2) [x, z_c]
    n: int          # int: rows of the profile
    r_tip: np.ndarray  # (3,) tool tip from the CoM, body (m)
    t_off: float    # s: the ceiling vanishes at this time (inf: never)

    @classmethod
    def from_config(cls, cfg: Any, scenario: Any) -> Contact:
        """``cfg.contact`` with the scenario's ceiling, at the tool's tip."""
        return contact_record(cfg.contact, scenario.ceiling, cfg.vehicle.tool.tip_body_m)


@njit(cache=True, _nrt=False, inline="always")  # once per derivative: inlined, not called
def tip_contact_force(contact: Contact, p_tip: np.ndarray, v_tip: np.ndarray, out: np.ndarray
                      ) -> tuple[float, float]:
    """Contact force of the law ``contact`` (:func:`contact_record`) on the tip at ``p_tip``
    moving at ``v_tip`` (world), into ``out`` (3, world, N); returns ``(f_n (N), delta (m))``,
    ``delta <= 0`` meaning no contact (then ``out`` is zero)."""
    profile, n, k, lam = contact.profile, contact.n, contact.k, contact.lam
    mu, v_eps = contact.mu, contact.v_eps
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    inside, delta, n0, n2 = ceiling_contact_geometry(profile, n, p_tip[0], p_tip[2])
    if not inside:
        return 0.0, -math.inf
    if delta <= 0.0:
        return 0.0, delta
    vn = v_tip[0] * n0 + v_tip[2] * n2
    fn = k * delta * (1.0 - lam * vn)
    if fn <= 0.0:
        return 0.0, delta
    vt0 = v_tip[0] - vn * n0
    vt1 = v_tip[1]
    vt2 = v_tip[2] - vn * n2
    scale = mu * fn / math.sqrt(vt0 * vt0 + vt1 * vt1 + vt2 * vt2 + v_eps * v_eps)
    out[0] = fn * n0 - scale * vt0
    out[1] = -scale * vt1
    out[2] = fn * n2 - scale * vt2
    return fn, delta


def contact_record(cfg: Any, ceiling: np.ndarray | None, r_tip: np.ndarray) -> Contact:
    """The record of a :class:`~aphi.config.models.ContactConfig` with the scenario's ceiling
    (None: no contact)."""
    prof = np.zeros((2, 2)) if ceiling is None else np.asarray(ceiling, dtype=float)
    return Contact(int(ceiling is not None), float(cfg.stiffness_N_per_m),
                   float(cfg.hunt_crossley_s_per_m), float(cfg.friction_mu),
                   float(cfg.stiction_velocity_mps), prof,
                   0 if ceiling is None else int(prof.shape[0]), np.asarray(r_tip, dtype=float),
                   math.inf if cfg.removed_at_s is None else float(cfg.removed_at_s))

