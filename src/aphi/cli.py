"""Command line: ``aphi run``, ``aphi reproduce``, ``aphi config show``, ``aphi list``."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from aphi.config import ConfigError, Remark1Warning, list_presets, load_config
from aphi.config.models import AphiConfig

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Aerial physical interaction with quadrotors through IDA-PBC.")
config_app = typer.Typer(no_args_is_help=True, help="Inspect configurations.")
app.add_typer(config_app, name="config")

console = Console(stderr=True)
out_console = Console()

ConfigOpt = Annotated[str, typer.Option("--config", "-c",
                                        help="Preset name or TOML file (default: paper).")]
SetOpt = Annotated[list[str] | None, typer.Option(
    "--set", "-s", help="Override a config entry, e.g. --set idapbc.k_d=2.0 (repeatable).")]
StackOpt = Annotated[str, typer.Option(
    "--stack", help="Flight stack: ideal (as configured) or realistic (rotor model + "
    "UKF state estimate).")]


def _fail(message: str) -> typer.Exit:
    console.print(f"[bold red]error:[/] {message}")
    return typer.Exit(code=2)


def _load(config: str, overrides: list[str] | None) -> AphiConfig:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", Remark1Warning)
        try:
            cfg = load_config(config, overrides or [])
        except ConfigError as exc:
            raise _fail(str(exc)) from None
    for w in caught:
        if issubclass(w.category, Remark1Warning):
            console.print(f"[yellow]warning:[/] {w.message}")
    return cfg


def _with_stack(cfg: AphiConfig, stack: str) -> AphiConfig:
    from aphi.config import with_stack

    try:
        return with_stack(cfg, stack)
    except ValueError as exc:
        raise _fail(f"--stack: {exc}") from None


def _run_one(name: str, cfg: AphiConfig, out: Path) -> dict:
    from aphi.experiments import REGISTRY, run_experiment
    from aphi.sim.simulator import SimulationError

    if name not in REGISTRY:
        raise _fail(f"unknown experiment {name!r}; registered: {', '.join(sorted(REGISTRY))}")
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task(name, total=1.0)

        def progress(stage: str, fraction: float) -> None:
            bar.update(task, completed=fraction, description=f"{name}: {stage}")

        try:
            result = run_experiment(name, cfg, out, progress)
        except (SimulationError, ValueError) as exc:
            raise _fail(f"{name}: {exc}") from None
    ok = all(c.holds for c in result.claims)
    mark = "[green]claims hold[/]" if ok else "[red]some claims do not hold[/]"
    out_console.print(f"{name}: {result.summary} ({mark}) -> {out}/metrics.json")
    return {"ok": ok}


@app.command()
def run(
    experiment: Annotated[str, typer.Argument(help="Experiment name (see `aphi list`).")],
    config: ConfigOpt = "paper",
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Output folder.")] = None,
    set_: SetOpt = None,
    stack: StackOpt = "ideal",
) -> None:
    """Run one experiment; writes metrics.json, figures and logs into --out."""
    cfg = _with_stack(_load(config, set_), stack)
    _run_one(experiment, cfg, out or Path("runs") / experiment)


@app.command()
def reproduce(
    config: ConfigOpt = "paper",
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("runs"),
    set_: SetOpt = None,
) -> None:
    """Run every registered experiment and write OUT/index.html; the experiments with key
    metrics (hover-push, ceiling) run again with the realistic flight stack (OUT/NAME-realistic)
    and the report shows both side by side (also in OUT/stack_comparison.json)."""
    from aphi.experiments import REGISTRY
    from aphi.experiments.registry import compare_stacks
    from aphi.report import write_index

    cfg = _load(config, set_)
    out.mkdir(parents=True, exist_ok=True)
    dirs = {}
    for name in REGISTRY:
        dirs[name] = out / name
        _run_one(name, cfg, dirs[name])
    comparison = {}
    realistic = _with_stack(cfg, "realistic")
    for name, exp in REGISTRY.items():
        if not exp.key_metrics:
            continue
        d = out / f"{name}-realistic"
        dirs[f"{name}-realistic"] = d
        _run_one(name, realistic, d)
        ideal_m = json.loads((dirs[name] / "metrics.json").read_text())["metrics"]
        real_m = json.loads((d / "metrics.json").read_text())["metrics"]
        comparison[name] = compare_stacks(ideal_m, real_m, exp.key_metrics)
    (out / "stack_comparison.json").write_text(json.dumps(comparison, indent=2))
    index = write_index(out, dirs, comparison)
    out_console.print(f"report: {index}")


@app.command()
def sweep(
    spec: Annotated[Path, typer.Argument(help="Sweep spec (TOML).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sweep"),
    resume: Annotated[bool, typer.Option(help="Continue a sweep: compute missing chunks.")] = False,
    workers: Annotated[int, typer.Option(help="Start a local Dask cluster of N workers.")] = 0,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler, tcp://HOST:PORT.")] = None,
    csv: Annotated[bool, typer.Option(help="Also write samples.csv.")] = False,
    sample: Annotated[int | None, typer.Option(
        help="Rerun this one sample alone (by its index) and print its row.")] = None,
) -> None:
    """Run a parameter sweep; writes samples.parquet, summary.json and figures into --out."""
    from aphi.sweep import load_spec, run_chunk, run_sweep, samples
    from aphi.sweep.plots import heatmap, metric_vs_param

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
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total} chunks"), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task(f"sweep {sp.name}", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        try:
            res = run_sweep(sp, out, resume=resume, workers=workers, scheduler=scheduler,
                            csv=csv, progress=progress)
        except ConfigError as exc:
            raise _fail(str(exc)) from None
    keys = [p.key for p in sp.param]
    for metric in sp.metrics:
        safe = metric.replace("/", "_")
        metric_vs_param(res.rows, keys[0], metric, out / f"{safe}_vs_{keys[0]}.png")
        if len(keys) >= 2:
            heatmap(res.rows, keys[0], keys[1], metric, out / f"{safe}_heatmap.png")
    n_ok = sum(r["status"] == "ok" for r in res.rows)
    out_console.print(f"sweep {sp.name}: {len(res.rows)} samples ({n_ok} ok, "
                      f"{len(res.rows) - n_ok} failed or invalid; {res.computed} chunks "
                      f"computed) -> {out}/samples.parquet")


@app.command("list")
def list_experiments() -> None:
    """List the registered experiments."""
    from aphi.experiments import REGISTRY

    for exp in REGISTRY.values():
        out_console.print(f"{exp.name:<14} {exp.title} ({exp.paper_section})")


@config_app.command("show")
def config_show(
    name: Annotated[str, typer.Argument(help="Preset name or TOML file.")] = "paper",
    set_: SetOpt = None,
) -> None:
    """Print a validated configuration as JSON (after overrides)."""
    cfg = _load(name, set_)
    out_console.print_json(json.dumps(cfg.model_dump(mode="json")))
    k_R_ok = cfg.idapbc.remark1_holds
    console.print(f"Remark 1 (K_R positive definite): {'holds' if k_R_ok else 'does NOT hold'}")


@config_app.command("presets")
def config_presets() -> None:
    """List the shipped presets."""
    for p in list_presets():
        out_console.print(p)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
