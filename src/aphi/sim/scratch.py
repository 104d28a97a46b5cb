"""The work arrays of one vehicle's control step (:class:`LoopScratch`): the signals the
step's stages hand each other (the measured state, the reference, the controller's wrench)
and each kernel's scratch, declared once with their shapes; allocated zero-filled once per
:func:`~aphi.sim.loop.advance` call by the generated :func:`~aphi.sim.views.new_scratch`.
"""

# aphi-kernel-constants: the compiled loop reads this module's constants (the cache's digest)

from __future__ import annotations

from typing import Annotated, NamedTuple

import numpy as np

from aphi._records import Field
from aphi.control.idapbc import CONTROLLER_TMP_ROWS
from aphi.sensing.ukf import UKF_WS_ROWS
from aphi.sim.integrator import WORK_ROWS
from aphi.sim.params import NXS

__all__ = ["COMP_ROWS", "LoopScratch"]

COMP_ROWS = 34
"""Rows of the actuator compensation's scratch (``LoopScratch.comp``)."""


class LoopScratch(NamedTuple):
    """Work arrays of one vehicle's control step (the fields the log reads are named)."""

    work: Annotated[np.ndarray, Field((WORK_ROWS, NXS))]    # RK4 and derivative scratch
    ftwork: Annotated[np.ndarray, Field((WORK_ROWS, NXS))]  # F/T sampling scratch
    ctmp: Annotated[np.ndarray, Field((CONTROLLER_TMP_ROWS, 6))]  # controller scratch
    otmp: Annotated[np.ndarray, Field((20, 6))]         # observer scratch
    ukf_ws: Annotated[np.ndarray, Field((UKF_WS_ROWS, 16))]  # filter scratch
    w_tmp: Annotated[np.ndarray, Field((6,))]
    T: Annotated[np.ndarray, Field((3, 3))]             # T(eta) of the true state
    T_est: Annotated[np.ndarray, Field((3, 3))]         # T of the estimate
    R: Annotated[np.ndarray, Field((3, 3))]             # true rotation
    R_meas: Annotated[np.ndarray, Field((3, 3))]        # rotation of the state the ctrl sees
    q: Annotated[np.ndarray, Field((6,))]               # true [p, eta]
    q_dot: Annotated[np.ndarray, Field((6,))]           # true [v, eta_dot]
    qm: Annotated[np.ndarray, Field((6,))]              # the controller's [p, eta]
    qdm: Annotated[np.ndarray, Field((6,))]             # the controller's [v, eta_dot]
    omega_hat: Annotated[np.ndarray, Field((3,))]       # the estimate's angular velocity
    x_true: Annotated[np.ndarray, Field((16,))]         # true state, filter layout (NEES)
    p_d: Annotated[np.ndarray, Field((3,))]             # reference
    v_d: Annotated[np.ndarray, Field((3,))]
    a_ff: Annotated[np.ndarray, Field((3,))]            # tracker feed-forward (integral)
    f_press: Annotated[np.ndarray, Field((1,))]         # pressing force of the reference (N)
    eta_star: Annotated[np.ndarray, Field((3,))]
    u_o: Annotated[np.ndarray, Field((4,))]
    w_ctrl: Annotated[np.ndarray, Field((6,))]          # the wrench the controller uses
    w_tip: Annotated[np.ndarray, Field((6,))]
    comp: Annotated[np.ndarray, Field((COMP_ROWS, 6))]  # actuator-compensation scratch
    w_before: Annotated[np.ndarray, Field((3,))]        # body rate before a physics step
