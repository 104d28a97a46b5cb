"""``aphi reproduce --jobs N``: experiments in spawned worker processes, and the kernels
compiled ahead in child processes on a cold cache."""

from __future__ import annotations

import contextlib
import os
import warnings
from pathlib import Path
from typing import Any, cast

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


def _reproduce_worker(conn: Any, threads: int) -> None:
    """A worker process of ``aphi reproduce --jobs N``: experiments one at a time, each task
    ``(name, cfg, out_dir)`` from ``conn`` (its own end of a pipe to the parent) and each
    result back through it, until ``None`` or the parent's end closes."""
    _worker_init()
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        message = _run_one(*task)
        try:
            conn.send(message)
        except Exception as exc:       # something that does not pickle: a stand-in of its kind
            conn.send(("error", _stand_in(message[1] if message[0] == "error" else exc),
                       message[2] if message[0] == "error" else ""))


def _stand_in(exc: BaseException) -> BaseException:
    """An exception that pickles, of the kind the parent reports the same way as ``exc``
    (a divergence, a refused write, a refused input), with its text."""
    from aphi.report.outputs import OutputError
    from aphi.sim.simulator import SimulationError

    text = f"{exc}"
    for kind in (SimulationError, OutputError, ValueError):
        if isinstance(exc, kind):
            return kind(text)
    return RuntimeError(f"{type(exc).__name__}: {text}")


def _run_one(name: str, cfg: AphiConfig, out_dir: str) -> tuple[Any, ...]:
    """One experiment in a worker: its checks and its run into ``out_dir`` (inside the
    report's temporary folder); ``("ok", summary, claims)`` or ``("error", exception, the
    worker's traceback)``."""
    try:
        from aphi.experiments.registry import prepare_experiment

        # the configuration's warnings were shown once by the parent's checks of every one
        warnings.simplefilter("ignore", Remark1Warning)
        # the parent checked every case's stability before the first experiment started
        prepared = prepare_experiment(name, cfg, Path(out_dir), check_stability=False)
        try:
            result = prepared.run(None)
        finally:
            prepared.discard()
        return ("ok", result.summary, list(result.claims))
    except BaseException as exc:  # everything goes back to the parent, which decides
        import traceback

        from aphi.sim.simulator import SimulationError

        if isinstance(exc, SimulationError):
            exc.log = None                        # the partial log stays in the worker
        return ("error", exc, traceback.format_exc())


def _worker_init() -> None:
    """A worker's start. Ctrl-C is the parent's to handle (it stops every worker); and a
    worker whose parent is gone (killed with SIGTERM or SIGKILL, which leave no time to stop
    it) ends within a second instead of running its experiment on."""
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


STOP_WAIT_S = 10.0
"""How long stopping waits for a killed worker to be reaped (s); the wait is bounded."""


def _stop_workers(procs: list[Any]) -> None:
    """Kill every worker still running and reap it (each wait bounded); a second Ctrl-C
    meanwhile does not cut the cleanup short. Each worker has its own pipe, so a worker
    killed while it was sending leaves nothing half-read that another wait could block on
    (the deadlock of a shared result queue)."""
    for _ in range(3):
        try:
            for proc in procs:
                if proc.is_alive():
                    proc.kill()
            for proc in procs:
                proc.join(STOP_WAIT_S)
            return
        except KeyboardInterrupt:
            continue


def _run_parallel(plan: list[tuple[str, str, AphiConfig]], dirs: dict[str, Path], out: Path,
                  jobs: int) -> None:
    """Run the plan's experiments ``jobs`` at a time in (spawned) worker processes, each with
    its own pipe to this one, the longest first; each one's result line is printed as it
    finishes. A failure stops the others and is reported as ``_execute`` reports it; Ctrl-C
    stops every worker. Every wait is bounded: this process waits on the workers' pipes in
    one-second slices, and stopping a worker waits at most :data:`STOP_WAIT_S` for it."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    # the ceiling slides run longest, the realistic stack longer than the ideal one
    order = sorted(plan, key=lambda x: (x[1] != "ceiling", not x[0].endswith("-realistic")))
    threads = max(1, (os.cpu_count() or 1) // jobs)
    todo = list(order)
    idle: list[Any] = []                             # pipes of workers waiting for a task
    busy: dict[Any, tuple[str, str]] = {}            # pipe -> (sub, name) it runs
    pipes: list[Any] = []                            # every pipe, closed at the end
    procs: list[Any] = []
    shown = _VERBOSITY["level"] >= 0
    status = console.status("") if shown and console.is_terminal else None
    if status is not None:
        status.start()
    last = ""
    try:
        for _ in range(min(jobs, len(order))):
            mine, theirs = ctx.Pipe()
            proc = ctx.Process(target=_reproduce_worker, name="aphi-reproduce-worker",
                               args=(theirs, threads), daemon=True)
            proc.start()
            theirs.close()                           # the worker holds the only other end
            procs.append(proc)
            pipes.append(mine)
            idle.append(mine)
        while todo or busy:
            while todo and idle:
                sub, name, c = todo.pop(0)
                conn = idle.pop()
                busy[conn] = (sub, name)
                with contextlib.suppress(OSError):   # a worker gone: its pipe reads as
                    conn.send((name, c, str(dirs[sub])))  # ended, reported below
            now = (f"{len(order) - len(todo) - len(busy)}/{len(order)} experiments done; "
                   f"waiting for: {', '.join(sub for sub, _ in busy.values())}")
            if status is not None:
                status.update(now)
            elif shown and now != last:              # a log or CI: one line per change
                console.print(now, markup=False, highlight=False)
            last = now
            for ready in wait(list(busy), timeout=1.0):
                conn = cast(Any, ready)
                sub, name = busy[conn]
                try:
                    message = conn.recv()         # a live worker finishes what it sends
                except (EOFError, OSError):       # it ended without a word, or mid-message
                    unfinished = [x for x, _ in busy.values()] + [x for x, _, _ in todo]
                    raise _fail("a worker process ended abnormally while these experiments "
                                f"were running or waiting: {', '.join(unfinished)}; run with "
                                "--jobs 1 to see the error in this process", code=1) from None
                except Exception as exc:          # a result that does not unpickle
                    raise _fail(f"{name}: its result could not be read back from the worker "
                                f"({type(exc).__name__}: {exc}); run with --jobs 1",
                                code=1) from None
                busy.pop(conn)
                if message[0] == "error":
                    err = message[1]              # an unexpected one keeps where it was
                    err.add_note(f"in experiment {name}, in its worker process:\n{message[2]}")
                    with _experiment_errors(name):
                        raise err
                _print_result(name, message[1], message[2], out / sub)
                idle.append(conn)
        for conn in idle:
            with contextlib.suppress(OSError):       # a worker gone already: nothing to end
                conn.send(None)                      # done: each worker ends
        for proc in procs:
            proc.join(STOP_WAIT_S)
    except BaseException:
        _stop_workers(procs)                 # a failure or Ctrl-C: no worker runs on
        raise
    finally:
        if status is not None:
            status.stop()
        for conn in pipes:
            conn.close()
        for proc in procs:
            if proc.is_alive():              # one that did not end when told: stopped
                proc.kill()
                proc.join(STOP_WAIT_S)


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
