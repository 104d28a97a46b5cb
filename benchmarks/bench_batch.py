"""Benchmark (not a test): vehicle-steps per second of the batched compiled loop.

    python benchmarks/bench_batch.py [--sizes 1 100 1000 10000] [--seconds 1.0]

Two workloads, each at N vehicles advanced side by side (blocks of vehicles over threads):

* ``hover``: plain hover under the tracker + IDA-PBC (no sensors, no contact), the scenario
  peers such as crazyflow benchmark;
* ``interaction``: the full interaction loop of the ceiling task: contact at the tool tip, the
  F/T sensor and pipeline feeding the controller, both wrench observers, state noise;
* ``realistic``: hover on the realistic flight stack: rotor allocation and motor dynamics,
  the IMU and motion capture, and the UKF's estimate feeding the controller.

A vehicle-step is one physics (RK4) step of one vehicle; the controller runs every
``physics_hz / control_hz`` of them. Logging is reduced to one row in 1000 control steps.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from aphi import load_config
from aphi.config import with_stack
from aphi.experiments.ceiling import case_configs, ceiling_scenario
from aphi.sim import Scenario, simulate_batch


def _hover(n: int, seconds: float):
    cfg = load_config("paper")
    sc = Scenario.hover(cfg, seconds)
    sc.log_every = 1000
    return [cfg] * n, [sc] * n, round(seconds * cfg.rates.physics_hz)


def _realistic(n: int, seconds: float):
    cfg = with_stack(load_config("paper"), "realistic")
    sc = Scenario.hover(cfg, seconds)
    sc.log_every = 1000
    return [cfg] * n, [sc] * n, round(seconds * cfg.rates.physics_hz)


def _interaction(n: int, seconds: float):
    cfg = case_configs(load_config("paper", ["sensing.noise.velocity_mps=0.01"]))["big"]
    full = ceiling_scenario(cfg)
    sc = Scenario(reference=full.reference, duration_s=seconds + 2.0, ceiling=full.ceiling,
                  sensing="all", log_every=1000)
    return [cfg] * n, [sc] * n, round((seconds + 2.0) * cfg.rates.physics_hz)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 1000, 10000])
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}")
    print(f"{'workload':<12} {'vehicles':>9} {'vehicle-steps/s':>16} {'wall s':>8}")
    for name, build in (("hover", _hover), ("interaction", _interaction),
                        ("realistic", _realistic)):
        cfgs, scs, steps = build(1, 0.2)
        simulate_batch(cfgs, scs)                        # compile / load the kernels
        for n in args.sizes:
            cfgs, scs, steps = build(n, args.seconds)
            t = time.perf_counter()
            simulate_batch(cfgs, scs, chunk_s=1e9)
            wall = time.perf_counter() - t
            print(f"{name:<12} {n:>9} {n * steps / wall:>16,.0f} {wall:>8.2f}")


if __name__ == "__main__":
    main()
