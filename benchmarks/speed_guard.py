"""Speed guard (run by CI, not a test): the loop's speed as a ratio to a reference kernel timed
in the same process, against the ratios recorded in ``speed_guard.json``.

    python benchmarks/speed_guard.py            # check: exit 1 if a ratio fell too far
    python benchmarks/speed_guard.py --record   # measure and record the ratios

The reference is a fixed, minimal workload compiled here: a plain RK4 rigid-body step (12
states, ZYX Euler angles, NED) at 2 kHz with a PD attitude and altitude law at 1 kHz, over the
same number of vehicles and steps as aphi's loop. A slow or busy machine slows both alike, so
the ratio ``aphi vehicle-steps/s / reference vehicle-steps/s`` measures aphi's code, not the
machine. Each workload (aphi's hover, its full interaction loop, its realistic stack) is timed
against the reference several times, interleaved, on one thread, and the median ratio is
compared with the recorded one: below 60 % of it fails (a loop twice as slow is at 50 %).
Both figures and the ratio are printed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ["NUMBA_NUM_THREADS"] = "1"    # aphi's batch and the reference both on one thread

import numpy as np
from numba import njit

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _machine import machine  # noqa: E402

RECORD = HERE / "speed_guard.json"
VEHICLES = 16
FLOOR = 0.6
"""A ratio below this fraction of the recorded one fails the guard: a loop twice as slow lands
at 0.5, below it with a margin for timing noise (under a full load of other processes the
ratios moved by far less)."""


@njit(cache=False, nogil=True)
def _derivative(x: np.ndarray, thrust: float, tau: np.ndarray, m: float, g: float,
                J: np.ndarray, out: np.ndarray) -> None:
    phi, theta, psi = x[6], x[7], x[8]
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    # third column of R = Rz Ry Rx (body z axis in the world, NED)
    b0 = cp * st * cf + sp * sf
    b1 = sp * st * cf - cp * sf
    b2 = ct * cf
    for j in range(3):
        out[j] = x[3 + j]
    out[3] = -thrust * b0 / m
    out[4] = -thrust * b1 / m
    out[5] = g - thrust * b2 / m
    w0, w1, w2 = x[9], x[10], x[11]
    out[6] = w0 + sf * st / ct * w1 + cf * st / ct * w2
    out[7] = cf * w1 - sf * w2
    out[8] = (sf * w1 + cf * w2) / ct
    c0 = J[1] * w1 * w2 - J[2] * w2 * w1
    c1 = J[2] * w2 * w0 - J[0] * w0 * w2
    c2 = J[0] * w0 * w1 - J[1] * w1 * w0
    out[9] = (tau[0] - c0) / J[0]
    out[10] = (tau[1] - c1) / J[1]
    out[11] = (tau[2] - c2) / J[2]


@njit(cache=False, nogil=True)
def reference_hover(x: np.ndarray, n_control: int, work: np.ndarray) -> None:
    """Vehicles ``x`` (n, 12) over ``n_control`` control steps at 1 kHz, 2 physics steps
    each: RK4 of the rigid body under a PD attitude and altitude law (the reference)."""
    m, g = 1.49, 9.81
    J = np.array([0.01708, 0.0172, 0.0274])
    kp, kd, kz, kvz = 1.0, 0.2, 9.0, 6.0
    h = 0.0005
    tau = np.empty(3)
    for i in range(x.shape[0]):
        xi = x[i]
        k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
        for _ in range(n_control):
            thrust = (m * (g + kz * (xi[2] + 1.0) + kvz * xi[5])
                      / (math.cos(xi[6]) * math.cos(xi[7])))
            for j in range(3):
                tau[j] = -kp * xi[6 + j] - kd * xi[9 + j]
            for _s in range(2):
                _derivative(xi, thrust, tau, m, g, J, k1)
                for j in range(12):
                    xs[j] = xi[j] + 0.5 * h * k1[j]
                _derivative(xs, thrust, tau, m, g, J, k2)
                for j in range(12):
                    xs[j] = xi[j] + 0.5 * h * k2[j]
                _derivative(xs, thrust, tau, m, g, J, k3)
                for j in range(12):
                    xs[j] = xi[j] + h * k3[j]
                _derivative(xs, thrust, tau, m, g, J, k4)
                for j in range(12):
                    xi[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


def _time_reference(n: int, seconds: float) -> float:
    """Vehicle-steps (physics) per second of the reference."""
    x = np.zeros((n, 12))
    x[:, 2] = -1.0
    x[:, 6] = 0.05
    work = np.zeros((5, 12))
    n_control = round(seconds * 1000)
    t = time.perf_counter()
    reference_hover(x, n_control, work)
    wall = time.perf_counter() - t
    assert np.all(np.isfinite(x))
    return n * 2 * n_control / wall


def _time_aphi(workload: str, n: int, seconds: float) -> float:
    sys.path.insert(0, str(HERE))
    import bench_batch as b

    from aphi.sim import simulate_batch

    build = {"hover": b._hover, "interaction": b._interaction,
             "realistic": b._realistic}[workload]
    cfgs, scs, steps = build(n, seconds)
    t = time.perf_counter()
    simulate_batch(cfgs, scs, chunk_s=1e9)
    return n * steps / (time.perf_counter() - t)


WORKLOADS = {"hover": 10.0, "interaction": 4.0, "realistic": 1.0}
"""Simulated seconds per timing (enough for a few tenths of a second of wall time)."""


def measure(repeats: int) -> dict[str, dict[str, float]]:
    """Median ratio and rates of each workload, on one thread."""
    sys.path.insert(0, str(HERE))
    import bench_batch as b

    from aphi.sim import simulate_batch

    for build in (b._hover, b._interaction, b._realistic):     # compile / load the kernels
        cfgs, scs, _ = build(1, 0.05)
        simulate_batch(cfgs, scs)
    _time_reference(1, 0.01)
    out = {}
    for name, seconds in WORKLOADS.items():
        ratios, ours, refs = [], [], []
        for _ in range(repeats):
            r0 = _time_reference(VEHICLES, seconds)
            a = _time_aphi(name, VEHICLES, seconds)
            r1 = _time_reference(VEHICLES, seconds)
            ref = 0.5 * (r0 + r1)
            ratios.append(a / ref)
            ours.append(a)
            refs.append(ref)
        out[name] = {"ratio": statistics.median(ratios), "aphi_steps_per_s":
                     statistics.median(ours), "reference_steps_per_s": statistics.median(refs)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--record", action="store_true", help="record the measured ratios")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    got = measure(a.repeats)
    recorded = json.loads(RECORD.read_text()) if RECORD.exists() else None
    failed = []
    print(f"{'workload':<12} {'aphi steps/s':>14} {'reference':>14} {'ratio':>8} "
          f"{'recorded':>9} {'floor':>7}")
    for name, r in got.items():
        rec = (recorded or {}).get("ratios", {}).get(name)
        floor = None if rec is None else FLOOR * rec
        bad = floor is not None and r["ratio"] < floor
        failed += [name] if bad else []
        print(f"{name:<12} {r['aphi_steps_per_s']:>14,.0f} {r['reference_steps_per_s']:>14,.0f} "
              f"{r['ratio']:>8.4f} {rec if rec is not None else float('nan'):>9.4f} "
              f"{floor if floor is not None else float('nan'):>7.4f}"
              + ("  TOO SLOW AGAINST THE RECORDED RATIO" if bad else ""))
    if a.record:
        RECORD.write_text(json.dumps({
            "ratios": {k: round(v["ratio"], 5) for k, v in got.items()},
            "measured": {k: {kk: round(vv, 1) for kk, vv in v.items() if kk != "ratio"}
                         for k, v in got.items()},
            "machine": machine(),
            "date": time.strftime("%Y-%m-%d"),
            "vehicles": VEHICLES, "threads": 1}, indent=2) + "\n")
        print(f"recorded -> {RECORD}")
        return 0
    if recorded is None:
        print(f"no recorded ratios ({RECORD}); run with --record")
        return 1
    if failed:
        print(f"speed guard failed: {', '.join(failed)} below {FLOOR:g} x the recorded ratio")
        return 1
    print(f"speed guard: every ratio at or above {FLOOR:g} x the recorded one")
    return 0


if __name__ == "__main__":
    sys.exit(main())
