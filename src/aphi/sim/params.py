"""Compiled-loop containers: parameters and state of a batch of vehicles.

Every field has a leading vehicle dimension ``n``; a single run is ``n = 1``. The loop reads
vehicle ``i`` as ``P.field[i]``. These are plain namedtuples of float64/int64 arrays so numba
compiles (and caches) the loop for them; they are built from validated configs by
:mod:`aphi.sim.simulator`, never by hand.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["NXS", "STATUS_NONFINITE", "STATUS_OK", "STATUS_SINGULAR", "SimParams", "SimState"]

NXS = 15
"""Integrated state: plant (12) + energy supplied, dissipated, |supplied| (J)."""

STATUS_OK, STATUS_SINGULAR, STATUS_NONFINITE = 0, 1, 2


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
    trk_s_max: np.ndarray  # (n,)
    trk_psi: np.ndarray    # (n,)
    # timing
    dt_control: np.ndarray  # (n,) s
    n_sub: np.ndarray       # (n,) int64 physics substeps per control period
    # scheduled inputs (padded per vehicle)
    reference: np.ndarray   # (n, R, 4) waypoints [t, x, y, z]
    n_reference: np.ndarray  # (n,) int64
    schedule: np.ndarray    # (n, S, 12)
    wrench_table: np.ndarray  # (n, W, 7)


class SimState(NamedTuple):
    x: np.ndarray          # (n, NXS) plant state + energy integrals
    u: np.ndarray          # (n, 4) held plant input [u_t, u_r body]
    comps: np.ndarray      # (n, 5, 4) held IDA-PBC components
    eta_star: np.ndarray   # (n, 3) held attitude set point
    u_o: np.ndarray        # (n, 4) held high-level input
    w_ref: np.ndarray      # (n,) work done on H_d by set-point changes (J)
    k: np.ndarray          # (n,) int64 next control step
    status: np.ndarray     # (n,) int64 STATUS_*
