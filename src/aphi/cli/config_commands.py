"""``aphi config show``, ``init``, ``check`` and ``presets``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from aphi.cli.common import (
    SetOpt,
    StackOpt,
    _fail,
    _load,
    _system_errors,
    _warnings_once,
    _with_stack,
    config_app,
    console,
    out_console,
)
from aphi.cli.parallel import _compile_ahead
from aphi.config import ConfigError, list_presets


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
