"""Side-by-side benchmark against peers (not a test): crazyflow (JAX) and RotorPy.

    python benchmarks/bench_peers.py [--venv DIR] [--seconds 2.0] [--batch 1000]
        [--big 10000] [--json benchmarks/results/peers.json]

Installs crazyflow and rotorpy from PyPI into their own virtual environment (``--venv``,
default ``.bench-peers`` beside this file; reused when present), runs the same hover for
one vehicle and a batch with each (crazyflow like for like: its RK4 integrator at aphi's
2 kHz physics and 1 kHz control, and its Euler default at 500 Hz; fused JAX steps; RotorPy:
SE3 controller at 500 Hz) and aphi's plain hover, full interaction loop and realistic stack in
this environment (each timed three times, the median kept), then prints physics steps per
second, simulated vehicle-seconds per wall
second and the like-for-like ratios, so the comparison holds on whatever machine runs it. A
peer that fails to install or run is reported, not hidden. ``--json`` also writes the figures
with the machine, the date and the package versions (the input of the generated tables of
``docs/performance.md``: ``python docs/scripts/tables.py RUNS_DIR``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import textwrap
import time
import venv
from pathlib import Path

CRAZYFLOW = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from crazyflow.control import Control
    from crazyflow.sim import Sim
    try:
        from crazyflow.sim import Integrator
    except ImportError:
        from crazyflow.sim.integration import Integrator
    seconds, n, mode = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    if mode == "rk4":          # like for like: RK4 at 2 kHz, state/attitude control at 1 kHz
        sim = Sim(n_worlds=n, n_drones=1, control=Control.state, integrator=Integrator.rk4,
                  freq=2000, state_freq=1000, attitude_freq=1000, device="cpu")
    else:                      # its defaults: Euler at 500 Hz
        sim = Sim(n_worlds=n, n_drones=1, control=Control.state, freq=500, state_freq=500,
                  attitude_freq=500, device="cpu")
    sim.reset()
    cmd = np.zeros((sim.n_worlds, sim.n_drones, 16)); cmd[..., 2] = 1.0  # state command
    steps = int(seconds * sim.freq)
    sim.state_control(cmd); sim.step(steps)          # compile the fused n-step loop
    np.asarray(sim.data.states.pos)
    walls = []
    for _ in range(3):                               # the median of three timed calls
        t = time.perf_counter()
        sim.state_control(cmd); sim.step(steps)      # one fused call: the peer's best case
        np.asarray(sim.data.states.pos)
        walls.append(time.perf_counter() - t)
    wall = sorted(walls)[1]
    print(json.dumps({"steps_per_s": n * steps / wall, "sim_s_per_s": n * seconds / wall}))
""")

ROTORPY = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.trajectories.hover_traj import HoverTraj
    seconds = float(sys.argv[1])
    env = Environment(vehicle=Multirotor(quad_params), controller=SE3Control(quad_params),
                      trajectory=HoverTraj(), sim_rate=500)
    t = time.perf_counter()
    env.run(t_final=seconds, plot=False, animate_bool=False, verbose=False)
    wall = time.perf_counter() - t
    print(json.dumps({"steps_per_s": seconds * 500 / wall, "sim_s_per_s": seconds / wall}))
""")


def _venv(path: Path) -> Path:
    py = path / "bin" / "python"
    if not py.exists():
        venv.create(path, with_pip=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "crazyflow", "rotorpy"],
                       check=False)
    return py


def _peer(py: Path, code: str, *args: str) -> dict:
    # run inside the peers' environment folder: crazyflow attaches its drone models with an
    # empty MuJoCo prefix (``attach_body(body, "", ...)``), which makes MuJoCo warn into a
    # MUJOCO_LOG.TXT in the working folder; that file belongs there, not in the repository
    r = subprocess.run([str(py), "-c", code, *args], capture_output=True, text=True,
                       timeout=1800, cwd=py.parent.parent)
    if r.returncode != 0:
        return {"error": (r.stderr or r.stdout).strip().splitlines()[-1:]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def _aphi(seconds: float, n: int, workload: str) -> dict:
    sys.path.insert(0, str(Path(__file__).parent))
    import bench_batch as b

    from aphi.sim import simulate_batch

    build = {"hover": b._hover, "interaction": b._interaction, "realistic": b._realistic}[workload]
    cfgs, scs, _ = build(1, 0.2)
    simulate_batch(cfgs, scs)
    cfgs, scs, steps = build(n, seconds)
    walls = []
    for _ in range(3):                               # the median of three timed runs
        t = time.perf_counter()
        simulate_batch(cfgs, scs, chunk_s=1e9)
        walls.append(time.perf_counter() - t)
    wall = sorted(walls)[1]
    sim_s = steps / cfgs[0].rates.physics_hz
    return {"steps_per_s": n * steps / wall, "sim_s_per_s": n * sim_s / wall}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--venv", type=Path, default=Path(__file__).parent / ".bench-peers")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--big", type=int, default=10000, help="a second, bigger batch (0: none)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    py = _venv(args.venv)
    sec, nb, big = str(args.seconds), str(args.batch), str(args.big)
    rows = {
        "crazyflow RK4 2 kHz / 1 kHz, 1 vehicle": _peer(py, CRAZYFLOW, sec, "1", "rk4"),
        f"crazyflow RK4 2 kHz / 1 kHz, {nb} vehicles": _peer(py, CRAZYFLOW, sec, nb, "rk4"),
        "crazyflow Euler 500 Hz (default), 1 vehicle": _peer(py, CRAZYFLOW, sec, "1", "euler"),
        f"crazyflow Euler 500 Hz (default), {nb} vehicles": _peer(py, CRAZYFLOW, sec, nb,
                                                                 "euler"),
        "RotorPy SE3 500 Hz, 1 vehicle": _peer(py, ROTORPY, sec),
        "aphi hover RK4 2 kHz / 1 kHz, 1 vehicle": _aphi(args.seconds * 10, 1, "hover"),
        f"aphi hover RK4 2 kHz / 1 kHz, {nb} vehicles": _aphi(args.seconds, args.batch, "hover"),
        "aphi interaction loop, 1 vehicle": _aphi(args.seconds * 5, 1, "interaction"),
        f"aphi interaction loop, {nb} vehicles": _aphi(args.seconds, args.batch, "interaction"),
        f"aphi realistic stack, {nb} vehicles": _aphi(args.seconds, args.batch, "realistic"),
    }
    like = {"1 vehicle": ("aphi hover RK4 2 kHz / 1 kHz, 1 vehicle",
                          "crazyflow RK4 2 kHz / 1 kHz, 1 vehicle"),
            f"{nb} vehicles": (f"aphi hover RK4 2 kHz / 1 kHz, {nb} vehicles",
                               f"crazyflow RK4 2 kHz / 1 kHz, {nb} vehicles")}
    if args.big:
        rows[f"crazyflow RK4 2 kHz / 1 kHz, {big} vehicles"] = _peer(py, CRAZYFLOW, sec, big,
                                                                     "rk4")
        rows[f"aphi hover RK4 2 kHz / 1 kHz, {big} vehicles"] = _aphi(args.seconds, args.big,
                                                                      "hover")
        like[f"{big} vehicles"] = (f"aphi hover RK4 2 kHz / 1 kHz, {big} vehicles",
                                   f"crazyflow RK4 2 kHz / 1 kHz, {big} vehicles")
    print(f"{'simulator, workload':<52} {'physics steps/s':>16} {'vehicle-s / wall-s':>19}")
    for name, r in rows.items():
        if "error" in r:
            print(f"{name:<52} failed: {r['error']}")
        else:
            sim_s = r.get("sim_s_per_s", float("nan"))
            print(f"{name:<52} {r['steps_per_s']:>16,.0f} {sim_s:>19,.1f}")
    ratios = {}
    for label, (a, c) in like.items():
        if "error" not in rows[a] and "error" not in rows[c]:
            ratios[label] = rows[a]["steps_per_s"] / rows[c]["steps_per_s"]
            print(f"like for like, {label}: aphi / crazyflow RK4 = {ratios[label]:.2f}")
    if args.json is not None:
        from importlib import metadata

        sys.path.insert(0, str(Path(__file__).parent))
        from _machine import machine

        def version(py_exe: Path | None, pkg: str) -> str:
            if py_exe is None:
                try:
                    return metadata.version(pkg)
                except metadata.PackageNotFoundError:
                    return "not installed"
            r = subprocess.run([str(py_exe), "-c", f"from importlib import metadata; "
                                f"print(metadata.version({pkg!r}))"], capture_output=True,
                               text=True)
            return r.stdout.strip() or "not installed"

        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            "date": time.strftime("%Y-%m-%d"),
            "machine": machine(),
            "versions": {"aphi": version(None, "aphi"), "numba": version(None, "numba"),
                         "crazyflow": version(py, "crazyflow"), "jax": version(py, "jax"),
                         "rotorpy": version(py, "rotorpy")},
            "seconds": args.seconds, "batch": args.batch, "big": args.big,
            "rows": rows, "like_for_like": ratios}, indent=2) + "\n")
        print(f"-> {args.json}")
    else:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
