"""MuJoCo against the built-in physics: the contact mapping, the ceiling geometry, free flight
and a slide (issue: two physics engines that agree).

The references are MuJoCo itself (its soft-contact solver, its sphere-plane collision, its
rigid-body integration) and the built-in contact law, each computed independently."""

from __future__ import annotations

import numpy as np
import pytest

from aphi import load_config
from aphi.config.models import ContactConfig
from aphi.sim.contact import Contact, tip_contact_force

mujoco = pytest.importorskip("mujoco")

from aphi.sim.mujoco_backend import (  # noqa: E402
    TIP_RADIUS_M,
    depth_damping_solref,
    mujoco_contact_parameters,
    place_ceiling,
)

C = np.diag([1.0, -1.0, -1.0])


def _law(prof, k, lam):
    """The built-in contact law (frictionless) on the ceiling ``prof``."""
    return Contact(enabled=1, k=float(k), lam=float(lam), mu=0.0, v_eps=1e-3,
                   profile=np.ascontiguousarray(prof, dtype=float), n=prof.shape[0],
                   r_tip=np.zeros(3), t_off=np.inf)


def _tip_on_floor(ct, m, g):
    """A free body of ``m`` kg 0.1 m above a floor on a 3 mm sphere tip (RK4, 4 kHz, gravity
    ``g``), the tip-floor pair with ``ct``'s mapped MuJoCo contact parameters."""
    d = ct.mujoco_impedance
    xml = f"""<mujoco><option timestep="0.00025" gravity="0 0 {-g}" integrator="RK4"/>
<worldbody><geom name="floor" type="plane" size="1 1 0.1" contype="0" conaffinity="0"/>
<body name="b" pos="0 0 0.1"><freejoint/>
<inertial pos="0 0 0" mass="{m}" diaginertia="0.03 0.03 0.05"/>
<geom name="tip" type="sphere" size="0.003" pos="0 0 -0.1" mass="0" contype="0"
      conaffinity="0"/></body></worldbody>
<contact><pair geom1="tip" geom2="floor" condim="1" solref="-1 -1"
               solimp="{d} {d} 0.001 0.5 2"/></contact></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.pair_solref[0] = mujoco_contact_parameters(
        ct, float(model.body_invweight0[1, 0])).solref
    return model


@pytest.mark.parametrize("impedance", [1.0e-3, 1.0e-2, 0.2])
@pytest.mark.parametrize("k", [2.0e4, 5.0e4, 2.0e5])
def test_mapped_solref_gives_the_builtin_static_stiffness(impedance, k):
    """A 1.5 kg body resting on a sphere tip: MuJoCo's penetration is m g / k_c for every
    impedance (statics of the soft constraint, f = k_ref r / R)."""
    m, g = 1.5, 9.81
    ct = ContactConfig(stiffness_N_per_m=k, mujoco_impedance=impedance)
    model = _tip_on_floor(ct, m, g)
    data = mujoco.MjData(model)
    data.qpos[2] = 0.1 + 0.003
    for _ in range(16000):                       # 4 s: the damped bounce has died out
        data.qvel[3:] = 0.0
        mujoco.mj_step(model, data)
    assert data.ncon == 1
    np.testing.assert_allclose(-data.contact.dist[0], m * g / k, rtol=2e-3)


def test_ceiling_plane_gives_the_builtin_penetration_along_the_profile():
    """The plane placed by place_ceiling, against a sphere centred on the tip: MuJoCo's
    contact distance is minus the built-in penetration delta (tangent-line distance) at
    points over the dent, the bulge and the flat part."""
    cfg = load_config("paper")
    prof = np.ascontiguousarray(cfg.experiments.ceiling.surface.profile())
    xml = f"""<mujoco><worldbody>
<body name="ceiling" mocap="true"><geom name="ceiling" type="plane" size="0 0 1"
      contype="0" conaffinity="0"/></body>
<body name="tip" mocap="true"><geom name="tip" type="sphere" size="{TIP_RADIUS_M}"
      contype="0" conaffinity="0"/></body></worldbody>
<contact><pair geom1="tip" geom2="ceiling" condim="1" margin="0.01"/></contact></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    out = np.empty(3)
    checked = 0
    for x in np.linspace(prof[0, 0] + 0.01, prof[-1, 0] - 0.01, 60):
        zc = float(np.interp(x, prof[:, 0], prof[:, 1]))
        p = np.array([x, rng.uniform(-1, 1), zc + rng.uniform(-5e-4, 2e-3)])   # NED
        assert place_ceiling(prof, p, TIP_RADIUS_M, data.mocap_pos[0], data.mocap_quat[0])
        data.mocap_pos[1] = C @ p
        mujoco.mj_forward(model, data)
        _, delta = tip_contact_force(_law(prof, 1.0, 0.0), p, np.zeros(3), out)
        assert data.ncon == 1
        np.testing.assert_allclose(data.contact.dist[0], -delta, atol=1e-9)
        checked += 1
    assert checked == 60
    # a tip inside the ceiling solid nearer to an end face than to the underside: the plane
    # goes on that end face, and MuJoCo's distance is again the built-in penetration
    for x_end, into in ((prof[-1, 0], -1.0), (prof[0, 0], 1.0)):
        p = np.array([x_end + into * 0.004, 0.2, prof[0, 1] - 0.05])       # 5 cm above
        assert place_ceiling(prof, p, TIP_RADIUS_M, data.mocap_pos[0], data.mocap_quat[0])
        data.mocap_pos[1] = C @ p
        mujoco.mj_forward(model, data)
        _, delta = tip_contact_force(_law(prof, 1.0, 0.0), p, np.zeros(3), out)
        np.testing.assert_allclose(delta, 0.004, rtol=1e-9)
        assert data.ncon == 1
        np.testing.assert_allclose(data.contact.dist[0], -delta, atol=1e-9)
        # MuJoCo's contact normal (plane to sphere, world z-up) is the end face's, along x
        np.testing.assert_allclose(np.abs(data.contact.frame[0][:3]), [1.0, 0.0, 0.0],
                                   atol=1e-9)
    # off the profile the plane is far away: no contact
    p = np.array([prof[-1, 0] + 0.05, 0.0, prof[-1, 1]])
    assert not place_ceiling(prof, p, TIP_RADIUS_M, data.mocap_pos[0], data.mocap_quat[0])
    data.mocap_pos[1] = C @ p
    mujoco.mj_forward(model, data)
    assert data.ncon == 0


def test_free_flight_hover_push_agrees_with_the_builtin_plant():
    """Same controller, same push (at the tool tip, through the F/T sensor in MuJoCo), 5 s at
    matched steps: position within 1 mm, attitude within 1 mrad; and the push is felt."""
    from aphi.experiments.ceiling.cross_check import free_flight

    r = free_flight(load_config("paper"))
    assert r["position_max_diff_m"] <= 1e-3
    assert r["attitude_max_diff_rad"] <= 1e-3
    assert r["holds"]


def test_flat_slide_agrees_between_engines():
    """The big-N slide along a flat ceiling: contact-loss fraction within 3 percentage points,
    normal-force mean within 5 % and std within 30 %, and the normal force is the pressing
    force (statics) in both."""
    from aphi.experiments.ceiling import case_configs, ceiling_metrics, ceiling_scenario
    from aphi.experiments.ceiling.cross_check import _mujoco, _run, flat_config

    flat = flat_config(case_configs(load_config("paper"))["big"])
    mb = ceiling_metrics(flat, _run(flat, ceiling_scenario(flat)))
    mm = ceiling_metrics(_mujoco(flat), _run(_mujoco(flat), ceiling_scenario(flat)))
    assert abs(mb["contact_loss_fraction"] - mm["contact_loss_fraction"]) <= 0.03
    assert mm["normal_force_mean_N"] == pytest.approx(mb["normal_force_mean_N"], rel=0.05)
    assert mm["normal_force_std_N"] == pytest.approx(mb["normal_force_std_N"], rel=0.30)
    press = flat.experiments.ceiling.press_force_N
    for m in (mb, mm):
        assert m["normal_force_mean_N"] == pytest.approx(press, rel=0.05)


def _restitution_builtin(ct, m, v0, h=2e-6):
    """A point mass of ``m`` kg thrown into the built-in ceiling at ``v0`` (no gravity, RK4):
    the rebound speed over the impact speed."""
    prof = np.array([[-1.0, 0.0], [1.0, 0.0]])
    out = np.empty(3)
    law = _law(prof, ct.stiffness_N_per_m, ct.hunt_crossley_s_per_m)

    def acc(z, v):
        tip_contact_force(law, np.array([0.0, 0.0, z]), np.array([0.0, 0.0, v]), out)
        return out[2] / m

    z, v = 1e-9, -v0
    for _ in range(int(0.5 / h)):
        k1 = (v, acc(z, v))
        k2 = (v + 0.5 * h * k1[1], acc(z + 0.5 * h * k1[0], v + 0.5 * h * k1[1]))
        k3 = (v + 0.5 * h * k2[1], acc(z + 0.5 * h * k2[0], v + 0.5 * h * k2[1]))
        k4 = (v + h * k3[1], acc(z + h * k3[0], v + h * k3[1]))
        z += h * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]) / 6
        v += h * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]) / 6
        if z > 1e-9 and v > 0.0:
            return v / v0
    raise AssertionError("no rebound")


def _restitution_mujoco(ct, m, v0):
    """The same throw in MuJoCo with the mapped contact parameters (sphere tip on a plane);
    with ``contact.mujoco_damping = "depth"`` the damping is rewritten before every step from
    the tip's depth, as the backend does."""
    model = _tip_on_floor(ct, m, 0.0)
    mc = mujoco_contact_parameters(ct, float(model.body_invweight0[1, 0]))
    data = mujoco.MjData(model)
    data.qpos[2] = 0.1 + 0.003 + 1e-7
    data.qvel[2] = -v0
    touched = False
    for _ in range(40000):
        if ct.mujoco_damping == "depth":
            model.pair_solref[0, 1] = depth_damping_solref(ct, mc, 0.1 + 0.003 - data.qpos[2])
        mujoco.mj_step(model, data)
        inside = data.ncon > 0 and data.contact.dist[0] < 0.0
        touched = touched or inside
        if touched and not inside and data.qvel[2] > 0.0:
            return data.qvel[2] / v0
    raise AssertionError("no rebound")


def test_the_two_impact_laws_bounce_alike_only_with_depth_damping():
    """A 1.5 kg body thrown at the contact (a bouncing-ball test of the two laws with the
    paper's contact, mapped as the engines use it). The built-in Hunt-Crossley law (damping
    proportional to the depth) dissipates more the harder the impact. MuJoCo with one
    constant damping (the Hunt-Crossley damping at the reference force's depth,
    ``mujoco_damping = "reference_depth"``) gives the same restitution at every impact speed,
    and at the speeds of a chattering tool (0.1 m/s and above) far more than the built-in
    law: a bounce the built-in law damps is sustained. With the damping rewritten from the
    depth before every step (``"depth"``, the default) MuJoCo's restitution is the built-in
    law's at every speed (within 0.01, a time-step effect)."""
    ct = load_config("paper").contact
    m = 1.5
    speeds = (0.03, 0.1, 0.3)
    e_hc = np.array([_restitution_builtin(ct, m, v) for v in speeds])
    const = ct.model_copy(update={"mujoco_damping": "reference_depth"})
    e_const = np.array([_restitution_mujoco(const, m, v) for v in speeds])
    assert ct.mujoco_damping == "depth"
    e_depth = np.array([_restitution_mujoco(ct, m, v) for v in speeds])
    assert np.all(np.diff(e_hc) < 0.0)                        # harder impact, less rebound
    np.testing.assert_allclose(e_const, e_const[0], rtol=0.01)  # speed-independent
    assert np.all(e_const[1:] > e_hc[1:] + 0.2)               # bounces more there
    np.testing.assert_allclose(e_depth, e_hc, atol=0.01)
