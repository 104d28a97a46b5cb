"""Compile the kernels before a long job, in child processes.

numba compiles a kernel on its first call and caches it on disk (``cache=True``). On a cold
cache the first run of the stepping loop spends most of a minute in LLVM, and the compiler's
memory (several hundred MB) stays with the process afterwards. :func:`ensure_compiled`
compiles the two sets of kernels a job needs (the built-in loop; the control step the MuJoCo
backend calls) in two child processes at once, so that the job itself only loads them from
the cache: the compile time of the smaller set is hidden behind the larger one and the
compiler's memory goes back to the system when the children end.

``python -m aphi._warmup PART`` compiles one set (``builtin`` or ``mujoco``).
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from pathlib import Path
from typing import Any

from aphi._numba_cache import cache_stamp_dir, sources_digest

PARTS = ("builtin", "mujoco")
_MARK = "aphi-kernels.compiled"


def _builtin_first(cfg: Any, scenario: Any) -> None:
    """Compile the kernels of :func:`~aphi.sim.loop.warm_up_signatures` (the control step's
    allocation, compensation and gain schedule, then the loop's physics) before the loop
    itself, for the argument types the loop passes them."""
    from aphi.sim.build import build_params, build_state
    from aphi.sim.loop import warm_up_signatures

    P = build_params([cfg], [scenario])
    S = build_state([cfg], [scenario], P)
    for kernel, types in warm_up_signatures(P, S):
        kernel.compile(types)


def compile_part(part: str) -> None:
    """Compile (or load) the kernels of ``part`` by running a few steps of each stack.

    The two sets compile at once, in two processes (:func:`ensure_compiled`), and share the
    control step's kernels (the observers, the tracker, the laws, the estimator): the first
    process to compile one caches it and the other loads it. The built-in set starts with the
    shared kernels the MuJoCo set reaches last (the allocation, the compensation, the gain
    schedule) and its own physics, while the MuJoCo set, whose control step comes first,
    compiles the other shared ones (the estimator, the observers, the tracker); the built-in
    loop then finds them cached, as the MuJoCo step finds the first ones."""
    from aphi.config import load_config, with_stack
    from aphi.config.explicit import set_path
    from aphi.experiments.ceiling.scenario import case_configs, ceiling_scenario

    cfg = load_config("paper")
    for stack in ("ideal", "realistic"):
        c = case_configs(with_stack(cfg, stack))["big"]
        if part == "builtin":
            from aphi.sim.simulator import simulate

            sc = ceiling_scenario(c)
            if stack == "ideal":
                _builtin_first(c, sc)
            sc.duration_s = 0.01
            simulate(c, sc)
        elif part == "mujoco":
            from aphi.sim.mujoco_backend import simulate_mujoco

            set_path(c, "physics", "mujoco")
            sc = ceiling_scenario(c)
            sc.duration_s = 0.01
            simulate_mujoco(c, sc)
        else:
            raise ValueError(f"unknown kernel set {part!r}; one of {PARTS}")


def _mark() -> Path | None:
    d = cache_stamp_dir()
    return None if d is None else d / _MARK


def kernels_compiled() -> bool:
    """True when the cache holds every kernel set for these sources (or cannot be written,
    so that compiling ahead would not help)."""
    mark = _mark()
    return mark is None or (mark.is_file() and mark.read_text().strip() == sources_digest())


def ensure_compiled() -> None:
    """Compile every kernel set in child processes unless :func:`kernels_compiled`. A set
    that fails to compile there is left to the job itself (which then reports the error where
    it happens)."""
    mark = _mark()
    if mark is None or kernels_compiled():
        return
    digest = sources_digest()
    procs = [subprocess.Popen([sys.executable, "-m", "aphi._warmup", p],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for p in PARTS]
    ok = all(p.wait() == 0 for p in procs)
    if ok:
        with contextlib.suppress(OSError):
            mark.write_text(digest)


if __name__ == "__main__":
    compile_part(sys.argv[1])
