"""Draw the frames of :mod:`aphi.report.animation3d` (run as a script in a child process
with ``MUJOCO_GL`` set: ``python _render3d_child.py SPEC.json``). It imports only numpy,
MuJoCo and Pillow, so it starts fast and a failing OpenGL driver cannot take the run down."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

D = np.diag([1.0, -1.0, -1.0])
"""aphi's NED world drawn in MuJoCo's z-up frame: ``D p``, ``D R D``."""
COLORS = ((0.83, 0.63, 0.09, 1.0), (0.48, 0.18, 0.55, 1.0), (0.16, 0.48, 0.69, 1.0),
          (0.75, 0.22, 0.17, 1.0))


def _scene_xml(n_cases: int, arm_m: float, d_s_body: np.ndarray, tip_body: np.ndarray,
               ceiling: np.ndarray | None, spacing_m: float) -> str:
    """MJCF of the scene: ground, ceiling segments and one free body per case."""
    # no shadows: under the ceiling they changed nothing visible, and drawing the shadow map
    # in software (llvmpipe) took a fifth of the render
    parts = ['<mujoco><visual><global offwidth="1280" offheight="720"/>'
             '<headlight ambient=".45 .45 .45" diffuse=".55 .55 .55" specular=".1 .1 .1"/>'
             '</visual><asset><texture type="skybox" builtin="gradient" rgb1=".93 .95 .98" '
             'rgb2=".68 .76 .86" width="256" height="256"/>'
             '<texture name="grid" type="2d" builtin="checker" rgb1=".86 .88 .9" '
             'rgb2=".74 .77 .8" width="256" height="256"/>'
             '<material name="grid" texture="grid" texrepeat="10 10"/></asset><worldbody>'
             '<light pos="0 0 6" dir="0 0 -1" diffuse=".5 .5 .5" castshadow="false"/>'
             '<geom type="plane" size="6 6 .1" material="grid"/>']
    if ceiling is not None:
        half_y = 0.5 * spacing_m * max(n_cases, 1) + 0.4
        for (x0, z0), (x1, z1) in zip(ceiling[:-1:10], ceiling[10::10], strict=False):
            zc = -0.5 * (z0 + z1)                         # the underside, z up
            cx, hx = 0.5 * (x0 + x1), 0.5 * abs(x1 - x0)
            parts.append(f'<geom type="box" pos="{cx:.4f} 0 {zc + 0.015:.4f}" '
                         f'size="{hx:.4f} {half_y:.3f} 0.015" rgba=".55 .6 .66 .9" '
                         'contype="0" conaffinity="0"/>')
    s = D @ d_s_body
    t = D @ tip_body
    for k in range(n_cases):
        r, g, b, a = COLORS[k % len(COLORS)]
        parts.append(f'<body name="v{k}" pos="0 0 1"><freejoint/>'
                     f'<geom type="box" size=".06 .06 .03" rgba="{r} {g} {b} {a}" mass="1"/>'
                     f'<geom type="capsule" fromto="{-arm_m} 0 0 {arm_m} 0 0" size=".012" '
                     f'rgba=".2 .2 .2 1"/><geom type="capsule" fromto="0 {-arm_m} 0 0 '
                     f'{arm_m} 0" size=".012" rgba=".2 .2 .2 1"/>')
        for x, y in ((arm_m, 0), (0, arm_m), (-arm_m, 0), (0, -arm_m)):
            parts.append(f'<geom type="cylinder" pos="{x} {y} .02" size=".11 .004" '
                         f'rgba="{r} {g} {b} .45"/>')
        parts.append(f'<geom type="cylinder" fromto="0 0 0 {s[0]} {s[1]} {s[2]}" size=".02" '
                     'rgba=".3 .3 .3 1"/>'
                     f'<geom type="capsule" fromto="{s[0]} {s[1]} {s[2]} {t[0]} {t[1]} '
                     f'{t[2]}" size=".008" rgba=".1 .1 .1 1"/>'
                     f'<geom type="sphere" pos="{t[0]} {t[1]} {t[2]}" size=".018" '
                     'rgba=".9 .1 .1 1"/></body>')
    parts.append("</worldbody></mujoco>")
    return "".join(parts)


def main(spec_path: str) -> None:
    """Draw the frames (runs in the child process, ``MUJOCO_GL`` already set)."""
    import mujoco
    from PIL import Image, ImageDraw, ImageFont

    spec = json.loads(Path(spec_path).read_text())
    data = np.load(spec["npz"])
    names, n_cases = spec["names"], len(spec["names"])
    ceiling = data["ceiling"] if data["ceiling"].size else None
    model = mujoco.MjModel.from_xml_string(_scene_xml(
        n_cases, spec["arm_m"], data["d_s_body"], data["tip_body"], ceiling, spec["spacing_m"]))
    mjd = mujoco.MjData(model)
    h, w = spec["height"], spec["width"]
    renderer = mujoco.Renderer(model, h, w)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation, cam.distance = spec["azimuth"], spec["elevation"], spec["dist"]
    pos, quat, force, tip = data["pos"], data["quat"], data["force"], data["tip"]
    frames = []
    n = pos.shape[1]
    try:
        font = ImageFont.load_default(size=16)
    except TypeError:                                    # Pillow < 10.1: one size only
        font = ImageFont.load_default()
    for j in range(n):
        for k in range(n_cases):
            mjd.qpos[7 * k: 7 * k + 3] = pos[k, j]
            mjd.qpos[7 * k + 3: 7 * k + 7] = quat[k, j]
        mujoco.mj_kinematics(model, mjd)
        cam.lookat[:] = pos[:, j].mean(axis=0)
        renderer.update_scene(mjd, camera=cam)
        scn = renderer.scene
        for k in range(n_cases):
            f = force[k, j]
            if np.linalg.norm(f) > 0.05 and scn.ngeom < scn.maxgeom:
                g = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                                    np.zeros(9), np.array([0.9, 0.1, 0.1, 1.0], np.float32))
                a, b = ((tip[k, j], tip[k, j] + spec["force_scale"] * f) if spec["tail_at_tip"]
                        else (tip[k, j] - spec["force_scale"] * f, tip[k, j]))
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.02, a, b)
                scn.ngeom += 1
        img = Image.fromarray(renderer.render())
        draw = ImageDraw.Draw(img)
        draw.text((10, 8), f"{spec['title']}   t = {data['t'][j]:5.1f} s", fill=(20, 20, 20),
                  font=font)
        for k, name in enumerate(names):
            c = tuple(int(255 * x) for x in COLORS[k % len(COLORS)][:3])
            draw.text((10, 30 + 20 * k), f"{name}", fill=c, font=font, stroke_width=1,
                      stroke_fill=(40, 40, 40))
        frames.append(img)
        if j % 10 == 0:
            print(f"frame {j + 1}/{n}", flush=True)
    frames[0].save(spec["out"], format="WEBP", save_all=True, append_images=frames[1:],
                   duration=int(1000 / spec["fps"]), loop=0, quality=70, method=2)
    print("done", flush=True)




if __name__ == "__main__":
    main(sys.argv[1])
