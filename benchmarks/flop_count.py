"""Benchmark (not a test): floating-point operations per hover vehicle-step, and the peak.

    python benchmarks/flop_count.py [--short 0.05] [--long 0.25]

Runs the compiled hover loop (tracker + IDA-PBC at 1 kHz, RK4 at 2 kHz, one vehicle) twice
under valgrind's ``lackey`` tool with ``--detailed-counts=yes``, for ``--short`` and
``--long`` simulated seconds, and divides the difference of the counted operations by the
difference of the physics steps: the interpreter start, imports and loading of the cached
kernels cancel. Lackey counts VEX IR operations by type; the float64 ALU operations (add,
sub, mul, div, sqrt, min/max, compare, conversion; a fused multiply-add counts once) are the
scalar figure, and vector operations (V128/V256) are reported beside it.

The machine's peak is estimated from its CPU flags and clock: scalar float64 is at most two
FMA per cycle per core (4 flops); with AVX-512 a core does 2 x 8 x 2 = 32 flops per cycle.
The kernels must already be compiled (run any hover first): compiling under lackey would take
hours. Needs ``valgrind`` on the PATH; without it the script says so and exits 1.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUN = """
import sys
import numpy as np
from aphi import load_config
from aphi.sim import Scenario
from aphi.sim.loop import LOG_WIDTH, advance
from aphi.sim.simulator import build_params, build_state

cfg = load_config("paper")
sc = Scenario.hover(cfg, 10.0)
sc.log_every = 100000
P = build_params([cfg], [sc])
S = build_state([cfg], [sc], P)
log = np.full((1, 2, LOG_WIDTH), np.nan)
advance(P, S, 1, log)
advance(P, S, 1 + round(float(sys.argv[1]) * cfg.rates.control_hz), log)
"""

COUNT = re.compile(r"==\d+==\s+(I1|I8|I16|I32|I64|I128|F32|F64|F128|V128|V256|D32|D64|D128)"
                   r"\s+([\d,]+)\s+([\d,]+)\s+([\d,]+)\s*$", re.MULTILINE)


def lackey_counts(script: Path, seconds: float) -> dict[str, int]:
    """ALU operation counts by IR type for one run of ``script`` over ``seconds``."""
    out = subprocess.run(
        ["valgrind", "--tool=lackey", "--detailed-counts=yes", "--smc-check=all-non-file",
         sys.executable, str(script), str(seconds)],
        capture_output=True, text=True, check=True,
        env={**os.environ, "NUMBA_NUM_THREADS": "1"},
    )
    alu: dict[str, int] = {}
    for m in COUNT.finditer(out.stderr):
        alu[m.group(1)] = int(m.group(4).replace(",", ""))
    if "F64" not in alu:
        raise RuntimeError("lackey printed no float64 counts:\n" + out.stderr[-2000:])
    return alu


def peak_per_core() -> tuple[float, float, float]:
    """(clock GHz, scalar float64 peak GFLOP/s, vector float64 peak GFLOP/s) of one core."""
    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    mhz = [float(v) for v in re.findall(r"cpu MHz\s*:\s*([\d.]+)", text)]
    ghz = max(mhz) / 1000.0 if mhz else float("nan")
    flags = re.search(r"flags\s*:\s*(.*)", text)
    fl = set(flags.group(1).split()) if flags else set()
    lanes = 8 if "avx512f" in fl else 4 if "avx2" in fl else 2
    fma = 2.0 if "fma" in fl or "avx512f" in fl else 1.0
    return ghz, ghz * 2 * fma, ghz * 2 * fma * lanes


def native_rate(seconds: float = 20.0) -> float:
    """Hover vehicle-steps/s of one vehicle, measured natively (kernels compiled first)."""
    import numpy as np

    from aphi import load_config
    from aphi.sim import Scenario
    from aphi.sim.loop import LOG_WIDTH, advance
    from aphi.sim.simulator import build_params, build_state

    cfg = load_config("paper")
    sc = Scenario.hover(cfg, seconds + 1.0)
    sc.log_every = 100000
    P = build_params([cfg], [sc])
    S = build_state([cfg], [sc], P)
    log = np.full((1, 2, LOG_WIDTH), np.nan)
    advance(P, S, 1, log)
    n = round(seconds * cfg.rates.control_hz)
    t0 = time.perf_counter()
    advance(P, S, 1 + n, log)
    return n * cfg.rates.physics_hz / cfg.rates.control_hz / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--short", type=float, default=0.05, help="simulated seconds, first run")
    ap.add_argument("--long", type=float, default=0.25, help="simulated seconds, second run")
    args = ap.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind not found: the FLOP count is not measured")
        return 1
    from aphi import load_config

    rates = load_config("paper").rates
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "hover_run.py"
        script.write_text(RUN)
        t0 = time.perf_counter()
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=2) as pool:   # the two runs side by side
            f_short = pool.submit(lackey_counts, script, args.short)
            f_long = pool.submit(lackey_counts, script, args.long)
            short, long = f_short.result(), f_long.result()
        wall = time.perf_counter() - t0
    steps = round((args.long - args.short) * rates.physics_hz)
    diff = {k: (long.get(k, 0) - short.get(k, 0)) / steps for k in long}
    ghz, scalar_peak, vector_peak = peak_per_core()
    f64 = diff["F64"]
    vec = diff.get("V128", 0.0) + diff.get("V256", 0.0)
    print(f"lackey runs: {wall:.0f} s wall; {steps} extra physics steps "
          f"({args.short} s -> {args.long} s simulated)")
    print(f"per vehicle-step: float64 ALU ops {f64:.0f}, vector ALU ops {vec:.0f}, "
          f"float32 {diff.get('F32', 0.0):.0f}, integer (I64) {diff.get('I64', 0.0):.0f}")
    print(f"core: {ghz:.2f} GHz; peak float64 per core {scalar_peak:.1f} GFLOP/s scalar, "
          f"{vector_peak:.1f} GFLOP/s vector")
    rate = native_rate()
    gflops = rate * f64 / 1e9
    print(f"native, one vehicle on one core: {rate / 1e6:.2f} M vehicle-steps/s -> "
          f"{gflops:.2f} GFLOP/s (FMA counted once) = {100 * gflops / scalar_peak:.0f} % of the "
          f"scalar peak, {100 * gflops / vector_peak:.1f} % of the vector peak")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
