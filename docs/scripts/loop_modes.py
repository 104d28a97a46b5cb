"""The loop's modes about hover on the realistic stack's rotors, for the docs' generated table.

    python docs/scripts/loop_modes.py [--out docs/data/loop_modes.json]

For each compensation, desired inertia ``N`` (roll and pitch) and motor constant ``T``: the
spectral radius of the whole loop linearized over one control period
(:func:`aphi.sim.linearize.closed_loop_eigenvalues`, true state) and its least stable mode as a
rate (1/s). ``docs/scripts/tables.py`` renders the table from the JSON.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

from aphi import load_config
from aphi.config import with_stack
from aphi.sim.linearize import closed_loop_eigenvalues

METHODS = ("none", "inverse_model", "rotor_speed_feedback")
N_VALUES = (0.004, 0.008, 0.03, 0.06)
T_VALUES = (0.005, 0.03, 0.04, 0.06)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parents[1] / "data" / "loop_modes.json")
    a = ap.parse_args()
    rows = []
    warnings.simplefilter("ignore")
    for N in N_VALUES:
        ideal = closed_loop_eigenvalues(load_config("paper", [f"idapbc.N=[{N}, {N}, 0.0274]"]))
        rows.append({"method": "ideal stack", "N": N, "T": None,
                     "radius": ideal["spectral_radius"],
                     "rate": [ideal["rate"][0].real, ideal["rate"][0].imag]})
        for method in METHODS:
            for T in T_VALUES:
                cfg = with_stack(load_config("paper", [
                    f"idapbc.N=[{N}, {N}, 0.0274]", f"vehicle.rotors.tau_motor_s={T}",
                    f"actuator_compensation.method={method}"]), "realistic")
                try:
                    r = closed_loop_eigenvalues(cfg)
                    rows.append({"method": method, "N": N, "T": T,
                                 "radius": r["spectral_radius"],
                                 "rate": [r["rate"][0].real, r["rate"][0].imag]})
                except ValueError as exc:           # diverged before the linearization
                    rows.append({"method": method, "N": N, "T": T, "radius": None,
                                 "rate": None, "error": str(exc)})
                print(rows[-1], flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "rows": rows}, indent=1)
                     + "\n")
    print(f"-> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
