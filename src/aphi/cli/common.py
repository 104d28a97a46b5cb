"""The command line's application, its shared options and helpers: loading a configuration,
the flight stack, progress, and how errors become exit codes and one-line messages."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from aphi.config import ConfigError, Remark1Warning, load_config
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


def _check_stability(name: str, cfg: AphiConfig) -> None:
    """Every case of ``name`` stable about hover, else exit 2 with the reason
    (:func:`aphi.experiments.registry.check_case_stability`)."""
    from aphi.experiments.registry import check_case_stability

    try:
        check_case_stability(name, cfg)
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
