"""The commands that do work: ``aphi run``, ``reproduce``, ``sweep``, ``export`` and ``list``."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aphi.cli.common import (
    ConfigOpt,
    NoStabilityOpt,
    SetOpt,
    StackOpt,
    _check_stability,
    _experiment_names,
    _fail,
    _interrupted,
    _load,
    _prepare,
    _progress_bar,
    _system_errors,
    _warnings_once,
    _with_stack,
    app,
    console,
    out_console,
)
from aphi.cli.parallel import (
    _compile_ahead,
    _execute,
    _run_parallel,
)
from aphi.config import ConfigError, Remark1Warning
from aphi.config.models import AphiConfig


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
            # every experiment's checks, before the first one runs: those of the inputs, then
            # (the kernels compiled ahead in child processes, which the linearization would
            # otherwise compile in this one, before them) every case's loop stability
            for sub, name, c in plan:
                _prepare(name, c, folder.tmp / sub, False).discard()  # type: ignore[operator]
            _compile_ahead()
            if not no_stability_check:
                for _, name, c in plan:
                    _check_stability(name, c)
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
