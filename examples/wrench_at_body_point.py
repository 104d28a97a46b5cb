"""A custom wrench profile at a point of the body, in aphi's simulator.

A 1 N lateral push ramped up over 0.2 s at a point 0.1 m forward of the CoM (body frame),
held, with the small and the big desired roll/pitch inertia of the paper. The push's torque
is mostly about yaw, whose desired inertia is the same in both cases, so the yaw response is
too; the roll response differs a little.

    python examples/wrench_at_body_point.py [--seconds 4]
"""

from __future__ import annotations

import argparse

import numpy as np

from aphi import load_config
from aphi._validation import number_in
from aphi.config.explicit import set_path
from aphi.config.models import WrenchProfileConfig
from aphi.sim import Scenario, simulate_batch


def main(seconds: float) -> None:
    push = WrenchProfileConfig(profile="ramp", start_s=1.0, duration_s=0.2,
                               force_world_N=np.array([0.0, 1.0, 0.0]),
                               point=np.array([0.1, 0.0, 0.0]))
    cfgs = []
    for N in (0.008, 0.03):
        c = load_config("paper")
        set_path(c, "idapbc.N", np.diag([N, N, 0.0274]))
        cfgs.append(c)
    logs = simulate_batch(cfgs, [Scenario.hover(c, seconds, wrenches=[push]) for c in cfgs])
    for c, log in zip(cfgs, logs, strict=True):
        print(f"N_xx = {c.idapbc.N[0, 0]:.3f}: peak yaw {np.abs(log['eta'][:, 2]).max():.4f} "
              f"rad, peak roll {np.abs(log['eta'][:, 0]).max():.4f} rad")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    # the push starts at 1 s and is ramped up over 0.2 s
    ap.add_argument("--seconds", type=number_in(1.5, 600.0, "--seconds"), default=4.0)
    main(ap.parse_args().seconds)
