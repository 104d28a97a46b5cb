"""A parameter sweep on a local Dask cluster (two worker processes).

Sweeps the translational damping k_bar_T under velocity noise (a grid of 4 values, 2 repeats
with different seeds) and prints the rms damping-injection force of each sample: it grows
with k_bar_T.

    python examples/sweep_local_dask.py [--out runs/example-sweep] [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from aphi.config import ConfigError
from aphi.sweep import load_spec, run_sweep

SPEC = """
name = "example-k-bar-T"
scenario = "hover"
overrides = ["sensing.noise.velocity_mps=0.02"]
sampling = "grid"
repeats = 2
chunk_size = 4
duration_s = 1.0
log_every = 10
metrics = ["rms_di_force_N"]

[[param]]
key = "idapbc.k_bar_T"
values = [0.0, 1.0, 2.0, 4.0]
"""


def main(out: Path, workers: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "spec.toml"
        path.write_text(SPEC)
        spec = load_spec(path)
    try:
        # resume=True: run twice, the second run finds the chunks done and only reads them
        result = run_sweep(spec, out, resume=True, workers=workers)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    for row in result.rows:
        print(f"k_bar_T = {row['idapbc.k_bar_T']:.1f}, seed {row['seed']}: rms w_di force "
              f"{row['rms_di_force_N']:.4f} N")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("runs/example-sweep"))
    ap.add_argument("--workers", type=int, choices=range(0, 65), metavar="0..64", default=2,
                    help="worker processes (0: in this process)")
    a = ap.parse_args()
    main(a.out, a.workers)
