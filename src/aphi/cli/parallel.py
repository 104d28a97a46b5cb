"""``aphi reproduce --jobs N``: experiments in spawned worker processes, and the kernels
compiled ahead in child processes on a cold cache."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

from rich.markup import escape

from aphi.cli.common import (
    _VERBOSITY,
    _experiment_errors,
    _fail,
    _print_result,
    _progress_bar,
    console,
)
from aphi.config import Remark1Warning
from aphi.config.models import AphiConfig


def _reproduce_worker(name: str, cfg: AphiConfig, out_dir: str, threads: int
                      ) -> tuple[str, list[Any]]:
    """One experiment of ``aphi reproduce --jobs N`` in a worker process: its checks, its run
    into ``out_dir`` (inside the report's temporary folder), and its summary and claims."""
    import numba

    from aphi.experiments.registry import prepare_experiment

    # the configuration's warnings were shown once by the parent's checks of every experiment
    warnings.simplefilter("ignore", Remark1Warning)
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    # the parent checked every case's stability before the first experiment started
    prepared = prepare_experiment(name, cfg, Path(out_dir), check_stability=False)
    try:
        result = prepared.run(None)
    finally:
        prepared.discard()
    return result.summary, list(result.claims)


def _worker_init() -> None:
    """A worker's initializer. Ctrl-C is the parent's to handle (it stops every worker), so a
    worker waiting for its next task prints no traceback; and a worker whose parent is gone
    (killed with SIGTERM or SIGKILL, which leave no time to stop it) ends within a second
    instead of running its experiment on."""
    import signal
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="aphi-parent-watch").start()


def _stop_pool(pool: Any) -> None:
    """Kill every worker of ``pool`` and reap them; a second Ctrl-C meanwhile does not cut the
    cleanup short."""
    for _ in range(3):
        try:
            procs = getattr(pool, "_processes", None) or {}
            for proc in list(procs.values()):
                proc.kill()
            pool.shutdown(wait=True, cancel_futures=True)
            return
        except KeyboardInterrupt:
            continue


def _run_parallel(plan: list[tuple[str, str, AphiConfig]], dirs: dict[str, Path], out: Path,
                  jobs: int) -> None:
    """Run the plan's experiments ``jobs`` at a time, each in its own (spawned) process, the
    longest first; each one's result line is printed as it finishes. A failure stops the
    others and is reported as ``_execute`` reports it; Ctrl-C stops every worker."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # the ceiling slides run longest, the realistic stack longer than the ideal one
    order = sorted(plan, key=lambda x: (x[1] != "ceiling", not x[0].endswith("-realistic")))
    threads = max(1, (os.cpu_count() or 1) // jobs)
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"),
                               initializer=_worker_init)
    try:
        running = {pool.submit(_reproduce_worker, name, c, str(dirs[sub]), threads): (sub, name)
                   for sub, name, c in order}
        shown = _VERBOSITY["level"] >= 0
        status = console.status("") if shown and console.is_terminal else None
        if status is not None:
            status.start()
        last = ""
        try:
            while running:
                now = (f"{len(order) - len(running)}/{len(order)} experiments done; waiting "
                       f"for: {', '.join(sub for sub, _ in running.values())}")
                if status is not None:
                    status.update(now)
                elif shown and now != last:          # a log or CI: one line per change
                    console.print(now, markup=False, highlight=False)
                last = now
                done, _ = wait(running, timeout=1.0, return_when=FIRST_COMPLETED)
                for fut in done:
                    sub, name = running.pop(fut)
                    try:
                        with _experiment_errors(name):
                            summary, claims = fut.result()
                    except BrokenProcessPool:
                        unfinished = [sub, *(x for x, _ in running.values())]
                        raise _fail("a worker process ended abnormally while these experiments "
                                    f"were running or waiting: {', '.join(unfinished)}; run "
                                    "with --jobs 1 to see the error in this process",
                                    code=1) from None
                    _print_result(name, summary, claims, out / sub)
        finally:
            if status is not None:
                status.stop()
    except BaseException:
        _stop_pool(pool)                     # a failure or Ctrl-C: no worker runs on
        raise
    pool.shutdown(wait=True)


def _execute(prepared, shown_out: Path) -> dict:  # type: ignore[no-untyped-def]
    name = prepared.experiment.name
    with _progress_bar("{task.percentage:>3.0f}%") as bar:
        task = bar.add_task(name, total=1.0)

        def progress(stage: str, fraction: float) -> None:
            bar.update(task, completed=fraction, description=f"{name}: {escape(stage)}")

        with _experiment_errors(name):
            result = prepared.run(progress)
    _print_result(name, result.summary, list(result.claims), shown_out)
    return {"ok": all(c.holds is not False for c in result.claims)}


def _compile_ahead() -> None:
    """On a cold kernel cache, compile the kernels in child processes first (see
    :mod:`aphi._warmup`)."""
    from aphi._warmup import ensure_compiled, kernels_compiled

    if not kernels_compiled():
        with console.status("compiling the kernels (once per install; the time it takes is "
                            "on the docs' performance page)"):
            ensure_compiled()
