"""Motion in 3D: an animation of the flights rendered with MuJoCo's offscreen renderer.

Each case's vehicle (its rotor arms and discs, the F/T sensor and the tool to its tip) is
posed at the logged position and attitude, beside the other cases, under the ceiling when the
run has one, with an arrow for the force on the tool tip (the contact force, or the push); the
time and the case names are written on each frame. Frames every ``frame_s`` of simulated time
are written as an animated WebP (Pillow), which the report embeds as an image.

Rendering needs an OpenGL context without a display: EGL (Debian's ``libegl1`` and Mesa) or
OSMesa (``libosmesa6``). MuJoCo picks its backend from ``MUJOCO_GL`` when it is first imported,
so the frames are drawn in a child process (``_render3d_child.py``) with ``MUJOCO_GL=egl``,
then ``osmesa``; its time is bounded, and when neither backend starts the animation is left
out with the reason (:class:`RenderUnavailableError`), never half written. The environment
variable ``APHI_ANIMATION_3D=0`` leaves it out on purpose (the test suite does, except where it
tests the animation).

World frame: aphi's NED is drawn in MuJoCo's z-up frame through ``D = diag(1, -1, -1)``
(x north, y west, z up): positions ``D p``, attitudes ``D R D``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aphi.model.frames import rotations_zyx
from aphi.sim.log import SimLog

if TYPE_CHECKING:
    from aphi.config.models import AphiConfig

__all__ = ["RenderUnavailableError", "render_animation", "render_or_note"]

D = np.diag([1.0, -1.0, -1.0])
CHILD = Path(__file__).with_name("_render3d_child.py")
"""The script that draws the frames, run as a file (it imports neither aphi nor numba)."""
BACKENDS = ("egl", "osmesa")
TIMEOUT_S = 600.0
"""Longest a rendering may take (s); beyond it the child is stopped and nothing is written."""


class RenderUnavailableError(RuntimeError):
    """No offscreen OpenGL backend could render (the message says why)."""


def render_animation(logs: dict[str, SimLog], path: Path, arm_m: float,
                     d_s_body_m: np.ndarray, tip_body_m: np.ndarray,
                     ceiling: np.ndarray | None = None, force: str = "f_contact",
                     frame_s: float = 0.1, fps: int = 10, title: str = "",
                     size: tuple[int, int] = (360, 640), spacing_m: float = 0.8,
                     view: tuple[float, float, float] = (135.0, -18.0, 2.0),
                     progress: Callable[[float], None] | None = None) -> Path:
    """Render the 3D animation of ``logs`` (one vehicle per case) to ``path`` (WebP).

    Parameters
    ----------
    logs
        Case name -> log, all of the same length.
    path
        The ``.webp`` file to write (written once complete).
    arm_m, d_s_body_m, tip_body_m
        The vehicle's rotor arm (m) and the sensor origin and the tool tip from the centre of
        mass (body frame, m).
    ceiling
        The ceiling's profile ``[x, z]`` (NED, m), or None.
    force
        The logged signal drawn as the arrow at the tool tip (5 cm per N): ``f_contact``, the
        surface's force on the tip, drawn from the tip; or ``w_tip``, its force part (a push),
        drawn into the tip.
    frame_s, fps
        Simulated time between frames (s) and frames per second of the animation.
    size
        ``(height, width)`` in pixels.
    spacing_m
        The cases are drawn side by side, this far apart along the world ``y`` axis.
    view
        Camera azimuth and elevation (degrees) and distance (m), looking at the cases' mean
        position.
    progress
        Called with the fraction done.

    Raises
    ------
    RenderUnavailableError
        No offscreen OpenGL backend could render; nothing is written.
    """
    from scipy.spatial.transform import Rotation

    first = next(iter(logs.values()))
    t = first.t
    dt = float(t[1] - t[0]) if len(t) > 1 else frame_s
    idx = np.arange(0, len(t), max(1, round(frame_s / dt)))
    offsets = (np.arange(len(logs)) - 0.5 * (len(logs) - 1)) * spacing_m
    pos, quat, fvec, tip = [], [], [], []
    for k, log in enumerate(logs.values()):
        p_ned, eta = _held(log["p"][idx]), _held(log["eta"][idx])
        p = p_ned @ D.T + np.array([0.0, offsets[k], 0.0])
        R = D @ rotations_zyx(eta) @ D                            # (n, 3, 3) in MuJoCo's frame
        q = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]      # w, x, y, z
        f = np.nan_to_num(log[force][idx][:, :3]) @ D.T
        pos.append(p)
        quat.append(q)
        fvec.append(f)
        tip.append(p + np.einsum("kij,j->ki", R, D @ tip_body_m))
    # the render's scratch lives beside ``path`` (inside the run's temporary output folder), so
    # a run that is interrupted or killed takes it along instead of leaving it in /tmp
    with tempfile.TemporaryDirectory(prefix=".aphi-render-", dir=Path(path).parent) as tmp:
        npz = Path(tmp) / "frames.npz"
        np.savez(npz, pos=np.array(pos), quat=np.array(quat), force=np.array(fvec),
                 tip=np.array(tip), t=t[idx], d_s_body=np.asarray(d_s_body_m, float),
                 tip_body=np.asarray(tip_body_m, float),
                 ceiling=np.zeros((0, 2)) if ceiling is None else np.asarray(ceiling, float))
        out = Path(tmp) / "animation.webp"
        spec = {"npz": str(npz), "out": str(out), "names": list(logs), "arm_m": arm_m,
                "height": size[0], "width": size[1], "fps": fps, "title": title,
                "spacing_m": spacing_m, "azimuth": view[0], "elevation": view[1],
                "dist": view[2], "force_scale": 0.05, "tail_at_tip": force == "f_contact"}
        spec_path = Path(tmp) / "spec.json"
        spec_path.write_text(json.dumps(spec))
        reasons = []
        for backend in BACKENDS:
            ok, why = _run_child(spec_path, backend, len(idx), progress)
            if ok and out.is_file():
                from aphi.report.outputs import atomic_write_bytes

                atomic_write_bytes(path, out.read_bytes())
                return path
            reasons.append(f"{backend}: {why}")
    raise RenderUnavailableError("no offscreen OpenGL backend rendered the 3D animation ("
                            + "; ".join(reasons) + "); install Debian's libegl1 and "
                            "libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)")


def _held(v: np.ndarray) -> np.ndarray:
    """``v`` with each non-finite row replaced by the last finite one before it (zeros before
    the first): a vehicle the simulator stopped stays where it stopped."""
    ok = np.all(np.isfinite(v), axis=1)
    if ok.all():
        return v
    last = np.maximum.accumulate(np.where(ok, np.arange(len(v)), -1))
    out = np.where((last >= 0)[:, None], v[np.maximum(last, 0)], 0.0)
    return np.asarray(out, dtype=float)


def render_or_note(logs: dict[str, SimLog], path: Path, cfg: AphiConfig,
                   **kwargs: Any) -> tuple[list[str], list[str]]:
    """:func:`render_animation` with the vehicle of ``cfg``; ``([file name], [])`` when it is
    written, ``([], [the reason])`` when no backend could render or the environment variable
    ``APHI_ANIMATION_3D`` is ``0`` (a run's figures and notes)."""
    if os.environ.get("APHI_ANIMATION_3D", "1").strip() == "0":
        return [], ["3D animation not rendered: APHI_ANIMATION_3D=0"]
    try:
        render_animation(logs, path, cfg.vehicle.rotors.arm_m, cfg.vehicle.tool.d_s_body_m,
                         cfg.vehicle.tool.tip_body_m, **kwargs)
    except (RenderUnavailableError, ValueError, OSError) as exc:    # never costs the run
        return [], [f"3D animation not rendered: {exc}"]
    return [path.name], []


def _run_child(spec_path: Path, backend: str, n_frames: int,
               progress: Callable[[float], None] | None) -> tuple[bool, str]:
    """Run :func:`_child` with ``MUJOCO_GL=backend`` for at most :data:`TIMEOUT_S`; its
    progress lines are read by a thread, so a child that stops writing cannot stall this one.
    Returns ``(ok, why not)``."""
    import queue
    import threading
    import time

    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    err_path = spec_path.with_name(f"stderr-{backend}.txt")
    lines: queue.Queue[str | None] = queue.Queue()
    with open(err_path, "w") as err:
        try:
            proc = subprocess.Popen([sys.executable, str(CHILD), str(spec_path)], env=env,
                                    stdout=subprocess.PIPE, stderr=err, text=True)
        except OSError as exc:
            return False, str(exc)

        def pump() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                lines.put(line)
            lines.put(None)

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.monotonic() + TIMEOUT_S
        try:
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    proc.kill()
                    proc.wait()
                    return False, f"took longer than {TIMEOUT_S:g} s"
                try:
                    line = lines.get(timeout=min(left, 1.0))
                except queue.Empty:
                    continue
                if line is None:
                    break
                if line.startswith("frame ") and progress is not None:
                    done = int(line.split()[1].split("/")[0])
                    progress(min(1.0, done / max(n_frames, 1)))
            rc = proc.wait(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return False, f"took longer than {TIMEOUT_S:g} s"
        except BaseException:
            proc.kill()
            proc.wait()
            raise
    if rc != 0:
        last = [x for x in err_path.read_text(errors="replace").splitlines() if x.strip()]
        return False, last[-1] if last else f"exit code {rc}"
    return True, ""
