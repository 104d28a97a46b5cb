"""Time and memory of ``aphi reproduce`` on a clean clone (not a test), cold and warm.

    python benchmarks/bench_reproduce.py [--json benchmarks/results/reproduce.json]

Clones the repository's committed state (``git clone`` of HEAD) into a temporary folder and
runs ``/usr/bin/time -v python -m aphi.cli reproduce`` there twice with this interpreter (its
packages) and the clone's sources first on ``sys.path``: *cold* (an empty kernel cache, so the
kernels compile first) and *warm* (the cache the first run left). Reports the wall time and
GNU time's "maximum resident set size": the peak of the largest single process (the compile
runs in two child processes at once; their sum is not measured).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine  # noqa: E402


def _timed(cmd: list[str], cwd: Path, env: dict[str, str]) -> dict[str, float]:
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=3600)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr[-3000:]}")
    wall = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", r.stderr)
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)
    if wall is None or rss is None:
        raise SystemExit(f"cannot read /usr/bin/time's report:\n{r.stderr[-2000:]}")
    h, m, s = wall.groups()
    return {"wall_s": round(int(h or 0) * 3600 + int(m) * 60 + float(s), 1),
            "max_rss_mb": round(int(rss.group(1)) / 1024, 0)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "aphi"
        subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(ROOT), str(clone)],
                       check=True)
        env = {**os.environ, "PYTHONPATH": str(clone / "src")}
        env.pop("NUMBA_CACHE_DIR", None)
        cmd = [sys.executable, "-m", "aphi.cli", "reproduce"]
        cold = _timed([*cmd, "--out", "runs-cold"], clone, env)
        print(f"cold: {cold}")
        warm = _timed([*cmd, "--out", "runs-warm"], clone, env)
        print(f"warm: {warm}")
    result = {"date": time.strftime("%Y-%m-%d"), "commit": commit,
              "machine": machine(),
              "cold": cold, "warm": warm}
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"-> {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
