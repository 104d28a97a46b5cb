"""MuJoCo called from the compiled loop (:mod:`aphi.sim.mujoco_physics`): ``mj_step`` and
``mj_forward`` called by name from numba on a model's and data's addresses give what the
Python bindings give on the same model, bit for bit, and MuJoCo's warnings raised inside a
compiled call reach the callback a run installs."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from aphi import load_config
from aphi.config.explicit import set_path

mujoco = pytest.importorskip("mujoco")

from aphi.experiments.ceiling.scenario import case_configs, ceiling_scenario  # noqa: E402
from aphi.sim.mujoco_model import TIP_RADIUS_M, C, _set_contact, build_mjcf, place_ceiling  # noqa: E402
from aphi.sim.mujoco_physics import load_mujoco_library, mj_forward, mj_step  # noqa: E402


@njit
def _steps(m: int, d: int, n: int) -> None:
    for _ in range(n):
        mj_step(m, d)
    mj_forward(m, d)


def _ceiling_model():
    cfg = case_configs(load_config("paper"))["big"]
    set_path(cfg, "physics", "mujoco")
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg, ceiling_scenario(cfg)))
    _set_contact(model, cfg)
    return model


def test_compiled_mj_step_equals_the_bindings_in_contact():
    """A tool pushed up into a flat ceiling (the tip 0.5 mm into it at the start) under a
    thrust and a torque: each compiled step (and forward) equals ``mujoco.mj_step`` (and
    ``mujoco.mj_forward``) on a twin of the data, in the state, the constraint forces and the
    F/T sensor reading, over 400 steps, the first dozen or more in contact."""
    load_mujoco_library()
    model = _ceiling_model()
    quad, tip = model.body("quad").id, model.geom("tip").id
    ceiling = model.body_mocapid[model.body("ceiling").id]
    twins = []
    for _ in range(2):
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        p_tip = C @ data.geom_xpos[tip]                       # NED
        flat = np.array([[p_tip[0] - 1.0, p_tip[2] + 5e-4], [p_tip[0] + 1.0, p_tip[2] + 5e-4]])
        place_ceiling(flat, p_tip, TIP_RADIUS_M, data.mocap_pos[ceiling],
                      data.mocap_quat[ceiling])
        data.xfrc_applied[quad] = [0.3, -0.2, 1.49 * 9.81 + 4.0, 0.01, -0.02, 0.005]
        mujoco.mj_forward(model, data)
        twins.append(data)
    a, b = twins
    in_contact = 0
    for _ in range(400):
        mujoco.mj_step(model, a)
        mujoco.mj_forward(model, a)
        _steps(model._address, b._address, 1)
        for name in ("qpos", "qvel", "qacc", "sensordata", "xmat"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_array_equal(a.efc_force[:a.nefc], b.efc_force[:b.nefc])
        assert a.time == b.time and a.ncon == b.ncon
        in_contact += a.ncon > 0
    assert in_contact > 10 and np.isfinite(a.qpos).all()


def test_a_warning_inside_a_compiled_step_reaches_the_callback():
    """MuJoCo's warning (a huge velocity) raised in a compiled ``mj_step`` goes to the
    warning callback, as the run installs it, and is counted in ``data.warning``."""
    load_mujoco_library()
    model = _ceiling_model()
    data = mujoco.MjData(model)
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        data.qvel[:] = 1e20
        _steps(model._address, data._address, 20)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert any("QVEL" in m for m in messages)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number >= 1
