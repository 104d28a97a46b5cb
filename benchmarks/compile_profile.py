"""Where a cold compile goes: numba's compile events, exclusive seconds per kernel.

Runs one kernel set of :mod:`aphi._warmup` (``builtin`` or ``mujoco``) on an empty kernel
cache of its own (a temporary ``NUMBA_CACHE_DIR``), listens to numba's ``numba:compile``
events and prints, per compiled dispatcher, the seconds spent compiling it and not its
callees (a callee compiled for the first time inside a caller's compile is booked to the
callee), largest first.

    python benchmarks/compile_profile.py builtin [--top 25] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("builtin", "mujoco"))
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--json", default=None, help="write the table as JSON here")
    ap.add_argument("--keep-cache", action="store_true",
                    help="use the current kernel cache (measures what is not cached)")
    args = ap.parse_args()
    if not args.keep_cache:
        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="aphi-compile-")
    from numba.core import event

    stack: list[list[float | str]] = []      # [name, start, callee time]
    total: dict[str, float] = {}

    class Listener(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            d = ev.data["dispatcher"]
            stack.append([d.py_func.__module__ + "." + d.py_func.__qualname__,
                          time.perf_counter(), 0.0])

        def on_end(self, ev: event.Event) -> None:
            name, start, inner = stack.pop()
            spent = time.perf_counter() - float(start)
            total[str(name)] = total.get(str(name), 0.0) + spent - float(inner)
            if stack:
                stack[-1][2] = float(stack[-1][2]) + spent

    t0 = time.perf_counter()
    with event.install_listener("numba:compile", Listener()):
        from aphi._warmup import compile_part

        compile_part(args.part)
    wall = time.perf_counter() - t0
    rows = sorted(total.items(), key=lambda kv: -kv[1])
    print(f"{args.part}: {wall:.1f} s wall, {sum(total.values()):.1f} s in numba's compiler, "
          f"{len(rows)} dispatchers")
    for name, s in rows[:args.top]:
        print(f"{s:8.1f} s  {name}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"part": args.part, "wall_s": wall, "kernels": dict(rows)}, fh, indent=1)


if __name__ == "__main__":
    sys.exit(main())
