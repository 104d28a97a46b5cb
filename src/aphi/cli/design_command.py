"""``aphi design SPEC.toml --out DIR``: gain synthesis for a contact task (:mod:`aphi.design`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aphi.cli.common import _fail, _interrupted, _progress_bar, _system_errors, app, out_console
from aphi.config import ConfigError


@app.command()
def design(
    spec: Annotated[Path, typer.Argument(metavar="SPEC.toml", help="Design spec (TOML).")],
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR",
                                      help="Output folder.")] = Path("design"),
    resume: Annotated[bool, typer.Option(
        help="Continue the study in --out (its storage, study.db).")] = False,
    workers: Annotated[int, typer.Option(
        min=0, metavar="N", help="Run the candidates' batches on a local Dask cluster of N "
        "workers.")] = 0,
    scheduler: Annotated[str | None, typer.Option(
        metavar="tcp://HOST:PORT", help="A running Dask scheduler.")] = None,
    wait_workers: Annotated[float, typer.Option(
        min=0.1, max=3600.0, metavar="SECONDS", help="With --scheduler: how long (s) the "
        "scheduler may have no worker before the study is refused.")] = 60.0,
    trial: Annotated[int | None, typer.Option(
        metavar="INDEX", help="Run this trial of the finished study in --out again alone and "
        "print it beside its stored row (exit 1 if they differ); writes nothing.")] = None,
) -> None:
    """Search the spec's gains (Optuna's NSGA-II, one generation as one batch of the loop):
    writes study.db, trials.parquet, front.parquet, front.png, chosen.toml,
    verification.json (the chosen design against the paper's big N on held-out scenarios,
    in each engine of verify_engines on each stack of verify_stacks) and (last)
    summary.json into --out. A study stopped half-way
    continues with --resume and gives the same front as a straight run."""
    from aphi.design import load_design_spec, run_design

    if workers and scheduler:
        raise _fail("give --workers (a local cluster) or --scheduler (a running one), not both")
    if trial is not None and (resume or workers or scheduler):
        raise _fail("--trial runs one trial again here; it takes no --resume, --workers or "
                    "--scheduler")
    try:
        sp = load_design_spec(spec)
        text = spec.read_text("utf-8")
    except ConfigError as exc:
        raise _fail(str(exc)) from None
    if trial is not None:
        import json

        from aphi.design.study import rerun_trial

        try:
            again = rerun_trial(sp, out, trial)
        except ConfigError as exc:
            raise _fail(str(exc)) from None
        out_console.print_json(json.dumps(again, default=float))
        if not again["same_as_stored"]:
            raise _fail(f"trial {trial} run alone differs from its stored row", code=1)
        return
    steps = sp.generations + len(sp.verification_cells)
    with _progress_bar("{task.completed}/{task.total} (generations, then verification)") as bar:
        task = bar.add_task(f"design {escape(sp.name)}", total=steps)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        try:
            with _system_errors(out, "keeps the study's storage (continue with --resume)"):
                res = run_design(sp, out, resume=resume, progress=progress, spec_text=text,
                                 workers=workers, scheduler=scheduler,
                                 wait_workers_s=wait_workers)
        except ConfigError as exc:
            raise _fail(str(exc)) from None
        except KeyboardInterrupt:
            raise _interrupted(f"the study's finished generations are kept in {out}/study.db;"
                               f" continue with: aphi design {spec} --out {out} --resume"
                               ) from None
    out_console.print(f"design {escape(sp.name)}: {res.n_trials} candidates, {res.n_feasible} "
                      f"feasible, {len(res.front)} on the Pareto front -> "
                      f"{escape(str(res.out))}/summary.json")
    if res.verification is not None:
        for c in res.verification["claims"]:
            detail = c.get("detail") or (
                f"chosen {c['chosen']:.4g} [{c['chosen_interval'][0]:.4g}, "
                f"{c['chosen_interval'][1]:.4g}], paper big N {c['paper_big_N']:.4g} "
                f"[{c['paper_big_N_interval'][0]:.4g}, {c['paper_big_N_interval'][1]:.4g}]"
                + (f"; {c['why']}" if "why" in c else ""))
            where = escape(f"[{c['engine']}, {c['stack']}]")
            out_console.print(f"  {where} {escape(c['claim'])}: "
                              f"{c['verdict']} ({escape(detail)})")
    if not res.front:
        raise _fail("no candidate satisfied every constraint (see trials.parquet)", code=1)
