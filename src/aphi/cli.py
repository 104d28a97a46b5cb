"""Command line: ``aphi run``, ``aphi reproduce``, ``aphi sweep``, ``aphi config show``,
``aphi list``.

Exit codes: 0 done; 1 the work ran but failed (a simulation diverged, no sweep sample
succeeded, the system refused a write: disk full, quota, read-only file system, out of
memory; the message names the path and the free space, the output folder is left as it
was); 2 bad input (configuration, experiment name, output folder, sweep spec), always
reported before any work starts, with a message naming the field and the reason; 130
interrupted (Ctrl-C): an interrupted run leaves its output folder as it was, an interrupted
sweep keeps its finished chunks for ``--resume``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from aphi.config import ConfigError, Remark1Warning, list_presets, load_config
from aphi.config.models import AphiConfig

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Aerial physical interaction with quadrotors through IDA-PBC.")
config_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None,
                         help="Write, inspect and check configurations.")
app.add_typer(config_app, name="config")

console = Console(stderr=True, soft_wrap=True)
out_console = Console(soft_wrap=True)

ConfigOpt = Annotated[str, typer.Option("--config", "-c", metavar="PRESET|FILE",
                                        help="Preset name or TOML file.")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", "-s", metavar="KEY=VALUE",
    help="Override a config entry, e.g. --set idapbc.k_d=2.0 (repeatable).")]
StackOpt = Annotated[str, typer.Option(
    "--stack", metavar="ideal|realistic", help="Flight stack: ideal (as configured) or "
    "realistic (rotor model + UKF state estimate).")]
NoStabilityOpt = Annotated[bool, typer.Option(
    "--no-stability-check", help="Fly cases whose loop is unstable about hover (by default "
    "each case's loop is linearized first, on the true state and with healthy rotors, and an "
    "unstable one refused, exit 2).")]

_VERBOSITY = {"level": 0}
"""-1 quiet (errors and results only), 0 normal (progress, warnings), 1 verbose (also the
log messages of the ``aphi`` logger)."""


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        out_console.print(f"aphi {version('aphi')}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="Print the version and exit.")] = False,
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="No progress: print only errors, warnings and each command's "
        "result line.")] = False,
    verbose: Annotated[bool, typer.Option(
        "--verbose", "-v", help="Also print the log messages of each stage.")] = False,
) -> None:
    """Aerial physical interaction with quadrotors through IDA-PBC."""
    import logging

    if quiet and verbose:
        raise _fail("give --quiet or --verbose, not both")
    _VERBOSITY["level"] = -1 if quiet else (1 if verbose else 0)
    logger = logging.getLogger("aphi")
    logger.setLevel(logging.DEBUG if verbose else logging.WARNING)
    if verbose and not logger.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s"))
        logger.addHandler(handler)


def _fail(message: str, code: int = 2) -> typer.Exit:
    console.print(f"[bold red]error:[/] {escape(message)}")
    return typer.Exit(code=code)


@contextmanager
def _warnings_once() -> Iterator[None]:
    """Show each distinct warning once, through the console (a Remark 1 warning is raised
    again by every configuration copy an experiment makes)."""
    seen: set[str] = set()

    def show(message: Warning | str, category: type[Warning], *args: Any, **kw: Any) -> None:
        text = str(message)
        if text not in seen:
            seen.add(text)
            console.print(f"[yellow]warning:[/] {escape(text)}")

    old = warnings.showwarning
    with warnings.catch_warnings():
        warnings.simplefilter("always", Remark1Warning)
        warnings.showwarning = show  # type: ignore[assignment]
        try:
            yield
        finally:
            warnings.showwarning = old


def _load(config: str, overrides: list[str] | None) -> AphiConfig:
    try:
        return load_config(config, overrides or [])
    except ConfigError as exc:
        raise _fail(str(exc)) from None


def _with_stack(cfg: AphiConfig, stack: str) -> AphiConfig:
    from aphi.config import with_stack

    try:
        return with_stack(cfg, stack)
    except ValueError as exc:
        raise _fail(f"--stack: {exc}") from None


class _PlainProgress:
    """Progress as plain lines (not on a terminal: a log file, CI): one line when the stage
    changes or at most every 10 s, so a long run shows it is alive without a bar."""

    def __init__(self) -> None:
        self._last: tuple[str, float] = ("", -1.0)
        self._t = 0.0
        self._total: float | None = None

    def __enter__(self) -> _PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, description: str, total: float | None = None) -> Any:
        self._total = total
        self._show(description, 0.0)
        return 0

    def update(self, task: Any, completed: float = 0.0, total: float | None = None,
               description: str | None = None) -> None:
        import time

        if total is not None:
            self._total = total
        desc = description if description is not None else self._last[0]
        now = time.monotonic()
        if desc != self._last[0] or now - self._t >= 10.0 or (
                self._total and completed >= self._total):
            self._show(desc, completed)

    def _show(self, desc: str, completed: float) -> None:
        import time

        self._t = time.monotonic()
        self._last = (desc, completed)
        if self._total in (None, 0):
            console.print(f"{desc}", highlight=False)
        elif self._total == 1.0:
            console.print(f"{desc} {100 * completed:.0f}%", highlight=False)
        else:
            console.print(f"{desc} {completed:g}/{self._total:g}", highlight=False)


class _NoProgress(_PlainProgress):
    """No progress at all (``--quiet``)."""

    def _show(self, desc: str, completed: float) -> None:
        return None


def _progress_bar(label: str) -> Progress | _PlainProgress:
    if _VERBOSITY["level"] < 0:
        return _NoProgress()
    if not console.is_terminal:
        return _PlainProgress()
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                    TextColumn(label), TimeElapsedColumn(), TimeRemainingColumn(),
                    console=console, transient=True)


def _prepare(name: str, cfg: AphiConfig, out: Path,  # type: ignore[no-untyped-def]
             check_stability: bool = True):
    """Every check of a run before any work (exit 2 with the reason)."""
    from aphi.experiments import REGISTRY
    from aphi.experiments.registry import prepare_experiment

    if name not in REGISTRY:
        raise _fail(f"unknown experiment {name!r}; registered: {', '.join(sorted(REGISTRY))}")
    try:
        return prepare_experiment(name, cfg, out, check_stability)
    except ValueError as exc:
        raise _fail(str(exc)) from None


@contextmanager
def _experiment_errors(name: str) -> Iterator[None]:
    """An experiment's failure as one line: a divergence or a refused write exits 1, a
    refusal of its inputs exits 2 (in this process or raised back from a worker)."""
    from aphi.report.outputs import OutputError
    from aphi.sim.simulator import SimulationError

    try:
        yield
    except (SimulationError, OutputError) as exc:
        raise _fail(f"{name}: {exc}", code=1) from None
    except ValueError as exc:
        raise _fail(f"{name}: {exc}") from None


def _print_result(name: str, summary: str, claims: list[Any], shown_out: Path) -> None:
    from aphi.experiments.registry import claims_summary

    mark = claims_summary(claims)
    color = "red" if any(c.holds is False for c in claims) else "green"
    out_console.print(f"{escape(name)}: {escape(summary)} ([{color}]{escape(mark)}[/]) "
                      f"-> {escape(str(shown_out))}/metrics.json")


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


@contextmanager
def _system_errors(where: Path, state: str = "is as it was") -> Iterator[None]:
    """The system's refusals during the work (disk full, quota, read-only file system, out
    of memory) as one line with exit code 1, saying what became of ``where``."""
    from aphi.report.outputs import OutputError, os_error_message

    try:
        yield
    except OutputError as exc:           # raised after the work (e.g. a result kept aside)
        raise _fail(str(exc), code=1) from None
    except OSError as exc:
        raise _fail(f"{os_error_message(exc, where)}; {where} {state}", code=1) from None
    except MemoryError:
        raise _fail("out of memory during the work; shorten the run, log less often "
                    f"(log_every) or run fewer vehicles at once; {where} {state}",
                    code=1) from None


def _interrupted(what: str) -> typer.Exit:
    console.print(f"[bold red]interrupted:[/] {escape(what)}")
    return typer.Exit(code=130)


def _experiment_names() -> str:
    from aphi.experiments import REGISTRY

    return ", ".join(sorted(REGISTRY))


@app.command()
def run(
    experiment: Annotated[str, typer.Argument(
        metavar="EXPERIMENT", help=f"One of: {_experiment_names()} (`aphi list`).")],
    config: ConfigOpt = "paper",
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", metavar="DIR", show_default="runs/EXPERIMENT",
        help="Output folder.")] = None,
    set_: SetOpt = None,
    stack: StackOpt = "ideal",
    rosbag: Annotated[bool, typer.Option(
        "--rosbag", help="Also write each log as a ROS 2 bag (MCAP) into rosbag2/.")] = False,
    no_stability_check: NoStabilityOpt = False,
) -> None:
    """Run one experiment; writes metrics.json, figures and logs into --out (replacing an
    earlier run of the same experiment there only once the new one is complete)."""
    with _warnings_once():
        cfg = _with_stack(_load(config, set_), stack)
        dest = out or Path("runs") / experiment
        prepared = _prepare(experiment, cfg, dest, not no_stability_check)
        prepared.rosbag = rosbag
        try:
            with _system_errors(dest):
                _compile_ahead()
                _execute(prepared, dest)
        except KeyboardInterrupt:
            raise _interrupted(f"nothing was written; {dest} is as it was") from None
        finally:
            prepared.discard()


@app.command()
def reproduce(
    config: ConfigOpt = "paper",
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR",
                                      help="Output folder.")] = Path("runs"),
    set_: SetOpt = None,
    jobs: Annotated[int, typer.Option(
        "--jobs", "-j", min=0, max=64, metavar="N",
        help="Experiments run at once, each in its own process; 0: one per CPU core (at most "
        "4); 1: one after the other in this process.")] = 0,
    no_stability_check: NoStabilityOpt = False,
) -> None:
    """Run every registered experiment and write OUT/index.html; the experiments with key
    metrics (hover-push, ceiling) run again with the realistic flight stack (OUT/NAME-realistic)
    and the report shows both side by side (also in OUT/stack_comparison.json). OUT is
    replaced as a whole once the report is complete."""
    from aphi.experiments import REGISTRY
    from aphi.experiments.registry import compare_stacks
    from aphi.report import write_index
    from aphi.report.outputs import OutputError, OutputFolder, atomic_write_text

    with _warnings_once():
        cfg = _load(config, set_)
        realistic = _with_stack(cfg, "realistic")
        plan: list[tuple[str, str, AphiConfig]] = [(n, n, cfg) for n in REGISTRY]
        plan += [(f"{n}-realistic", n, realistic) for n, e in REGISTRY.items()
                 if e.key_metrics]
        folder = OutputFolder(out, "reproduce", "reproduce")
        try:
            folder.check()
        except OutputError as exc:
            raise _fail(str(exc)) from None
        try:
            # every experiment's checks, before the first one runs
            for sub, name, c in plan:
                _prepare(name, c, folder.tmp / sub,   # type: ignore[operator]
                         not no_stability_check).discard()
            _compile_ahead()
            n_jobs = min(jobs or min(os.cpu_count() or 1, 4), len(plan))
            with _system_errors(out), folder as tmp:
                dirs: dict[str, Path] = {sub: tmp / sub for sub, _, _ in plan}
                if n_jobs <= 1:
                    for sub, name, c in plan:
                        _execute(_prepare(name, c, dirs[sub], False), out / sub)
                else:
                    _run_parallel(plan, dirs, out, n_jobs)
                comparison = {}
                for name, exp in REGISTRY.items():
                    if exp.key_metrics:
                        ideal_m = json.loads((dirs[name] / "metrics.json").read_text())
                        real_m = json.loads((dirs[f"{name}-realistic"] / "metrics.json"
                                             ).read_text())
                        comparison[name] = compare_stacks(ideal_m["metrics"],
                                                          real_m["metrics"], exp.key_metrics)
                atomic_write_text(tmp / "stack_comparison.json",
                                  json.dumps(comparison, indent=2))
                write_index(tmp, dirs, comparison)
        except KeyboardInterrupt:
            folder.discard()
            raise _interrupted(f"nothing was written; {out} is as it was") from None
        except typer.Exit:
            folder.discard()
            raise
    out_console.print(f"report: {escape(str(out / 'index.html'))}")


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(metavar="SPEC.toml", help="Sweep spec (TOML).")],
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR",
                                      help="Output folder.")] = Path("sweep"),
    resume: Annotated[bool, typer.Option(help="Continue a sweep: compute missing chunks.")] = False,
    workers: Annotated[int, typer.Option(min=0, metavar="N", help="Start a local Dask cluster of N "
                                                     "workers.")] = 0,
    scheduler: Annotated[str | None, typer.Option(
        metavar="tcp://HOST:PORT", help="A running Dask scheduler.")] = None,
    csv: Annotated[bool, typer.Option(help="Also write samples.csv.")] = False,
    sample: Annotated[int | None, typer.Option(
        metavar="INDEX",
        help="Rerun this one sample alone (by its index) and print its row.")] = None,
    wait_workers: Annotated[float, typer.Option(
        min=0.1, max=3600.0, metavar="SECONDS", help="With --scheduler: how long (s) the "
        "scheduler may have no worker before the sweep is refused.")] = 60.0,
) -> None:
    """Run a parameter sweep; writes samples.parquet, figures and (last) summary.json into
    --out. Finished chunks are kept: an interrupted sweep continues with --resume."""
    from aphi.sweep import load_spec, run_chunk, run_sweep, samples

    if workers and scheduler:
        raise _fail("give --workers (a local cluster) or --scheduler (a running one), not both")
    try:
        sp = load_spec(spec)
    except ConfigError as exc:
        raise _fail(str(exc)) from None
    if sample is not None:
        rows = samples(sp)
        if not 0 <= sample < len(rows):
            raise _fail(f"--sample must be in [0, {len(rows) - 1}], got {sample}")
        out_console.print_json(json.dumps(run_chunk(sp.model_dump_json(), [rows[sample]])[0]))
        return
    with _progress_bar("{task.completed}/{task.total} chunks") as bar:
        task = bar.add_task(f"sweep {escape(sp.name)}", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        try:
            with _system_errors(out, "keeps its finished chunks (continue with --resume)"):
                res = run_sweep(sp, out, resume=resume, workers=workers, scheduler=scheduler,
                                csv=csv, progress=progress, figures=True,
                                wait_workers_s=wait_workers)
        except ConfigError as exc:
            raise _fail(str(exc)) from None
        except KeyboardInterrupt:
            raise _interrupted(f"the finished chunks are kept in {out}/chunks; continue "
                               f"with: aphi sweep {spec} --out {out} --resume") from None
    for notice in res.notices:
        console.print(f"[yellow]note:[/] {escape(notice)}")
    n_ok = sum(r["status"] == "ok" for r in res.rows)
    out_console.print(f"sweep {escape(sp.name)}: {len(res.rows)} samples ({n_ok} ok, "
                      f"{len(res.rows) - n_ok} failed or invalid; {res.computed} chunks "
                      f"computed) -> {escape(str(out))}/samples.parquet")
    if n_ok == 0:
        bad = res.rows[0]
        raise _fail(f"no sample succeeded (sample 0: {bad['status']}: {bad['error']})",
                    code=1)


def _export_destination(run_dir: Path) -> Path:
    """The default folder of an export: ``RUN_DIR-rosbag2`` beside the run, or, for a run
    inside another output (a reproduce report), beside the outermost output, named after the
    run's path in it (``runs-hover-push-rosbag2``): never inside another output."""
    from aphi.report.outputs import enclosing_output

    run_dir = Path(os.path.abspath(run_dir))
    top = run_dir
    while (outer := enclosing_output(top)) is not None:
        top = outer
    if top == run_dir:
        return run_dir.with_name(run_dir.name + "-rosbag2")
    rel = run_dir.relative_to(top).as_posix().replace("/", "-")
    return top.with_name(f"{top.name}-{rel}-rosbag2")


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN_DIR",
                                            help="A folder written by `aphi run`.")],
    format_: Annotated[str, typer.Option(
        "--format", metavar="rosbag2",
        help="Output format: rosbag2 (ROS 2 bag, MCAP storage).")] = "rosbag2",
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", metavar="DIR", help="Output folder (default: RUN_DIR-rosbag2 beside "
        "the run, or beside the outermost output that holds it).")] = None,
) -> None:
    """Export a run's logs: one ROS 2 bag (MCAP) per log, with standard message types
    (poses, twists, wrenches, IMU, tf) and the other signals as a labelled array."""
    from aphi.report.outputs import OutputFolder, read_manifest, verify_manifest
    from aphi.report.rosbag import write_rosbag
    from aphi.sim.log import SimLog

    if format_ != "rosbag2":
        raise _fail(f"--format {format_!r}: only 'rosbag2' is supported")
    man = read_manifest(run_dir) if run_dir.is_dir() else None
    if man is None or man.get("kind") != "run":
        raise _fail(f"{run_dir}: not a folder written by `aphi run` (no run manifest)")
    problems = verify_manifest(run_dir)
    if problems:
        raise _fail(f"{run_dir}: the run's files do not match its manifest: {problems[0]}")
    logs = json.loads((run_dir / "metrics.json").read_text()).get("logs", [])
    if not logs:
        raise _fail(f"{run_dir}: the run has no logs to export")
    try:        # the run's own configuration: the sensor's frames, the IMU's covariances
        from aphi.config import config_from_dict

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Remark1Warning)
            run_cfg: AphiConfig | None = config_from_dict(
                json.loads((run_dir / "config.json").read_text()), set())
    except (OSError, ValueError) as exc:
        run_cfg = None
        console.print(f"[yellow]note:[/] {escape(str(run_dir))}/config.json could not be read "
                      f"({escape(str(exc).splitlines()[0])}); the bags have no sensor or tool "
                      "frames and no IMU covariances")
    dest = out or _export_destination(run_dir)
    folder = OutputFolder(dest, "rosbag2", str(man.get("name")))
    try:
        folder.check()
    except ValueError as exc:
        raise _fail(str(exc)) from None
    try:
        with _system_errors(dest), folder as tmp:
            for f in logs:
                log = SimLog.from_parquet(run_dir / f)
                for w in log.warnings:
                    console.print(f"[yellow]note:[/] {escape(f)}: {escape(w)}")
                write_rosbag(log, tmp / Path(f).stem, run_cfg)
    except KeyboardInterrupt:
        raise _interrupted(f"nothing was written; {dest} is as it was") from None
    out_console.print(f"{len(logs)} bag(s) -> {escape(str(dest))}")


@app.command("list")
def list_experiments() -> None:
    """List the registered experiments."""
    from aphi.experiments import REGISTRY

    for exp in REGISTRY.values():
        out_console.print(f"{exp.name:<14} {escape(exp.title)} ({escape(exp.paper_section)})")


@config_app.command("show")
def config_show(
    name: Annotated[str, typer.Argument(metavar="PRESET|FILE",
                                        help="Preset name or TOML file.")] = "paper",
    set_: SetOpt = None,
    format_: Annotated[str, typer.Option(
        "--format", metavar="toml|json", help="toml: every entry as TOML (loading it back "
        "makes every entry yours; to start a file of your own use `aphi config init`); "
        "json: the same as JSON.")] = "toml",
) -> None:
    """Print a validated configuration (after overrides), every entry."""
    from aphi.config.template import config_toml

    if format_ not in ("toml", "json"):
        raise _fail(f"--format must be toml or json, got {format_!r}")
    with _warnings_once():
        cfg = _load(name, set_)
    if format_ == "json":
        out_console.print_json(json.dumps(cfg.model_dump(mode="json")))
    else:
        out_console.print(config_toml(cfg), end="", markup=False, highlight=False,
                          soft_wrap=True)
    k_R_ok = cfg.idapbc.remark1_holds
    console.print(f"Remark 1 (K_R positive definite): {'holds' if k_R_ok else 'does NOT hold'}")


@config_app.command("init")
def config_init(
    file: Annotated[Path, typer.Argument(metavar="FILE.toml",
                                         help="The file to write (must not exist).")],
    from_: Annotated[str, typer.Option("--from", metavar="PRESET",
                                       help="The preset it starts from.")] = "paper",
    set_: SetOpt = None,
) -> None:
    """Write a commented TOML of the whole model to edit for your own vehicle: every entry
    with its meaning, unit and the preset's value (and the preset's reason for it),
    commented out under ``base = PRESET``; the entries given with --set are written active.
    Never replaces a file."""
    import os as _os
    import secrets

    from aphi.config.template import config_template

    if file.suffix != ".toml":
        raise _fail(f"{file}: a configuration file must end in .toml (that is how aphi "
                    "tells a file from a preset name)")
    if file.exists() or file.is_symlink():
        raise _fail(f"{file} exists; aphi config init never replaces a file: choose another "
                    "name or remove it yourself")
    if not file.parent.is_dir():
        raise _fail(f"{file}: the folder {file.parent} does not exist")
    with _warnings_once():
        try:
            text = config_template(from_, set_ or [])
        except ConfigError as exc:
            raise _fail(str(exc)) from None
    tmp = file.with_name(f".{file.name}.tmp-{_os.getpid()}-{secrets.token_hex(3)}")
    try:
        with _system_errors(file, "was not written"):
            tmp.write_text(text, encoding="utf-8")
            try:
                _os.link(tmp, file)        # never replaces: fails if FILE appeared meanwhile
            except FileExistsError:
                raise _fail(f"{file} appeared meanwhile; it was left as it is") from None
    finally:
        tmp.unlink(missing_ok=True)
    n = sum(1 for line in text.splitlines() if line.startswith("# ") and " = " in line)
    out_console.print(f"{escape(str(file))}: the model of {from_!r}, {n} entries to set "
                      f"(commented out); check it with: aphi config check {escape(str(file))}")


@config_app.command("check")
def config_check(
    name: Annotated[str, typer.Argument(metavar="PRESET|FILE",
                                        help="Preset name or TOML file.")] = "paper",
    set_: SetOpt = None,
    stack: StackOpt = "ideal",
) -> None:
    """Check a configuration before flying it: Remark 1, the hover and the hover-push's peak
    push inside the rotors' speed range (rotor model), the Sec. 2.4 disturbances of the
    configured noise, and the internal stability of the whole compiled loop about hover (the
    eigenvalues of its linearization, which see the modes a transfer function hides). Exits 2,
    naming what does not hold and what to change, if a check fails."""
    from aphi.config.check import check_config

    with _warnings_once():
        cfg = _with_stack(_load(name, set_), stack)
    _compile_ahead()                 # the loop's linearization runs the compiled kernels
    rows = check_config(cfg)
    for c in rows:
        mark = {True: "holds", False: "does NOT hold", None: "info"}[c.holds]
        out_console.print(f"{mark}: {c.label}" + (f" ({escape(c.detail)})" if c.detail else "")
                          + (f"; to fix: {escape(c.fix)}" if c.holds is False and c.fix
                             else ""))
    bad = [c.label for c in rows if c.holds is False]
    if bad:
        raise _fail("the configuration does not pass: " + "; ".join(bad))


@config_app.command("presets")
def config_presets() -> None:
    """List the shipped presets."""
    for p in list_presets():
        out_console.print(p)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
