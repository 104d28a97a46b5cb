"""Short runs of every experiment's flights and the numbers a regression test keeps of them
(``tests/data/regression.json``; :mod:`tests.test_regression`).

Regenerate the stored numbers only for a change that is meant to change results, and say in
the commit why: ``python tests/regression_runs.py --write``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from aphi import load_config
from aphi.config import with_stack
from aphi.experiments import ceiling, estimation, hover_push
from aphi.sim import Scenario, simulate
from aphi.sim.simulator import simulate_batch

DATA = Path(__file__).parent / "data" / "regression.json"
SIGNALS = ("p", "v", "eta", "eta_dot", "u", "u_actual", "w_ext", "w_ctrl", "H_d", "E_in",
           "E_diss", "E_act", "q_meas", "ft_com", "w_observer", "w_momentum", "f_normal",
           "rotor_speed", "omega_cmd", "est_nees", "w_tip", "f_contact", "penetration", "P_in",
           "P_diss", "P_act")


def _numbers(log) -> dict[str, list[float]]:       # type: ignore[no-untyped-def]
    """Per signal: the sum, the sum of squares and the last row (NaN-free parts)."""
    out = {"rows": [float(len(log))]}
    for name in SIGNALS:
        v = np.nan_to_num(np.asarray(log[name], dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
        out[name] = [float(v.sum()), float((v * v).sum()), *np.atleast_1d(v[-1]).tolist()]
    return out


def runs() -> dict[str, dict[str, list[float]]]:
    out: dict[str, dict[str, list[float]]] = {}
    base = load_config("paper", ["experiments.hover_push.duration_s=3"])
    for stack in ("ideal", "realistic"):
        cfg = with_stack(base, stack)
        cases = hover_push.case_configs(cfg)
        logs = simulate_batch(list(cases.values()),
                              [hover_push.scenario(c) for c in cases.values()])
        for name, log in zip(cases, logs, strict=True):
            out[f"hover-push {stack} {name}"] = _numbers(log)
        c = ceiling.case_configs(cfg)["big"]
        sc = ceiling.ceiling_scenario(c)
        sc.duration_s = 4.0
        out[f"ceiling {stack} big"] = _numbers(simulate(c, sc))
    for method in ("inverse_model", "rotor_speed_feedback"):
        cfg = with_stack(load_config("paper", ["experiments.hover_push.duration_s=3",
                                               f"actuator_compensation.method={method}"]),
                         "realistic")
        c = hover_push.case_configs(cfg)["big"]
        out[f"hover-push realistic {method}"] = _numbers(simulate(c, hover_push.scenario(c)))
    c = estimation.experiment_config(load_config("paper"), "biased")
    sc = estimation._scenario(c)
    sc.duration_s = 4.0
    out["estimation biased"] = _numbers(simulate(c, sc))
    cfg = load_config("paper", ["sensing.noise.velocity_mps=0.02", "sensing.noise.kind=uniform",
                                "sensing.noise.wrench=[0.5, 0.5, 0.5, 0.01, 0.01, 0]",
                                "sensing.wrench_source=observer", "seed=7"])
    out["noisy observer hover"] = _numbers(simulate(
        cfg, Scenario.hover(cfg, 2.0, wrenches=cfg.experiments.hover_push.push)))
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args()
    data = runs()
    if args.write:
        DATA.write_text(json.dumps(data, indent=1))
    print(json.dumps({k: v["rows"] for k, v in data.items()}))
