"""Side-by-side benchmark against peers (not a test): crazyflow (JAX) and RotorPy.

    python benchmarks/bench_peers.py [--venv DIR] [--seconds 2.0]

Installs crazyflow and rotorpy from PyPI into their own virtual environment (``--venv``,
default ``.bench-peers`` beside this file; reused when present), runs the same hover for
one vehicle with each (crazyflow: state control at 500 Hz, fused JAX steps; RotorPy: SE3
controller at 500 Hz) and aphi's plain hover and full interaction loop in this environment,
then prints steps per second and the ratios, so the comparison holds on whatever machine
runs it. A peer that fails to install or run is reported, not hidden.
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
    seconds, n = float(sys.argv[1]), int(sys.argv[2])
    sim = Sim(n_worlds=n, n_drones=1, control=Control.state, freq=500, state_freq=500,
              attitude_freq=500, device="cpu")
    sim.reset()
    cmd = np.zeros((sim.n_worlds, sim.n_drones, 16)); cmd[..., 2] = 1.0  # state command
    steps = int(seconds * sim.freq)
    sim.state_control(cmd); sim.step(steps)          # compile the fused n-step loop
    np.asarray(sim.data.states.pos)
    t = time.perf_counter()
    sim.state_control(cmd); sim.step(steps)          # one fused call: the peer's best case
    np.asarray(sim.data.states.pos)
    wall = time.perf_counter() - t
    print(json.dumps({"steps_per_s": n * steps / wall}))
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
    print(json.dumps({"steps_per_s": seconds * 500 / wall}))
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


def _aphi(seconds: float, n: int, workload: str) -> float:
    sys.path.insert(0, str(Path(__file__).parent))
    import bench_batch as b

    from aphi.sim import simulate_batch

    build = b._hover if workload == "hover" else b._interaction
    cfgs, scs, _ = build(1, 0.2)
    simulate_batch(cfgs, scs)
    cfgs, scs, steps = build(n, seconds)
    t = time.perf_counter()
    simulate_batch(cfgs, scs, chunk_s=1e9)
    return n * steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--venv", type=Path, default=Path(__file__).parent / ".bench-peers")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--batch", type=int, default=1000)
    args = ap.parse_args()
    py = _venv(args.venv)
    rows = {
        "crazyflow, 1 vehicle": _peer(py, CRAZYFLOW, str(args.seconds), "1"),
        f"crazyflow, {args.batch} vehicles": _peer(py, CRAZYFLOW, str(args.seconds),
                                                   str(args.batch)),
        "RotorPy, 1 vehicle": _peer(py, ROTORPY, str(args.seconds)),
        "aphi hover, 1 vehicle": {"steps_per_s": _aphi(args.seconds, 1, "hover")},
        f"aphi hover, {args.batch} vehicles": {"steps_per_s": _aphi(args.seconds, args.batch,
                                                                    "hover")},
        "aphi interaction loop, 1 vehicle": {"steps_per_s": _aphi(args.seconds, 1,
                                                                  "interaction")},
    }
    ref = rows["aphi hover, 1 vehicle"]["steps_per_s"]
    for name, r in rows.items():
        if "error" in r:
            print(f"{name:<38} failed: {r['error']}")
        else:
            print(f"{name:<38} {r['steps_per_s']:>14,.0f} steps/s   aphi-hover/this "
                  f"{ref / r['steps_per_s']:.2f}")


if __name__ == "__main__":
    main()
