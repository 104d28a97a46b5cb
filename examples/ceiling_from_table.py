"""The ceiling experiment on a custom ceiling profile given as a table of points.

A ceiling with a 1 cm step-like ramp (points [x, z] in m, NED: the ceiling is above, z < 0),
slid along with the big desired inertia; prints the contact metrics over the slide.

    python examples/ceiling_from_table.py [--speed 0.12]
"""

from __future__ import annotations

import argparse

from aphi import load_config
from aphi._validation import number_in
from aphi.config.explicit import set_path
from aphi.experiments.ceiling import case_configs, ceiling_metrics, ceiling_scenario
from aphi.sim import simulate_batch


def main(speed: float) -> None:
    cfg = load_config("paper")
    table = [[-0.5, -2.0], [0.2, -2.0], [0.3, -2.01], [0.8, -2.01], [1.2, -2.0]]
    set_path(cfg, "experiments.ceiling.surface.table", table)
    set_path(cfg, "experiments.ceiling.slide_speed_mps", speed)
    big = case_configs(cfg)["big"]
    log = simulate_batch([big], [ceiling_scenario(big)])[0]
    m = ceiling_metrics(big, log)
    print(f"slide completed: {m['slide_completed']}; contact lost "
          f"{m['contact_loss_fraction']:.1%} of the slide; normal force "
          f"{m['normal_force_mean_N']:.2f} +- {m['normal_force_std_N']:.2f} N")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--speed", type=number_in(0.01, 1.0, "--speed (m/s)"), default=0.12)
    main(ap.parse_args().speed)
